"""`python -m planedepth_train.synth --out DIR --drives N --frames M --seed S`."""

from __future__ import annotations

import sys
import time

from .config import parse_args
from .world import generate


def main(argv: list[str] | None = None) -> int:
    """Generate a synthetic KITTI-layout world; prints a one-line summary."""
    cfg = parse_args(argv)
    t0 = time.perf_counter()
    try:
        generate(cfg)
    except OSError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    dt = time.perf_counter() - t0
    n = cfg.drives * cfg.frames
    print(
        f"wrote {n} frames ({cfg.drives} drives x {cfg.frames}) at {cfg.width}x{cfg.height} to {cfg.out} "
        f"in {dt:.1f} s ({n / dt:.2f} frames/s, {cfg.n_workers} workers)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
