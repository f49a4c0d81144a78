"""Training entry point:

    python -m planedepth_train.train --config tiny|paper --data-root DIR --train-split FILE
        --val-split FILE --out RUN_DIR [--stage 1|2|3] [--teacher CKPT] [--steps N | --epochs N]
        [--resume | --force] [key=value ...]

Under `torchrun --nproc_per_node K` the same command runs DDP (see `distributed.py`).
RUN_DIR gets config.json, last.ckpt (atomic, every `ckpt_every` steps and at each epoch end),
best.ckpt (best validation Abs Rel), log.csv and curves.png. A RUN_DIR that already holds a
run is refused unless `--resume` (continue it exactly) or `--force` (start over, replacing it).

This module is the command line only and imports no torch (so `--help` answers at once); the
run itself is `trainer.py` (`one_step`, `validate`, ...), the optimiser `schedule.py`.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable
from pathlib import Path

from .config import SD_LABELS

#: Files whose presence makes RUN_DIR an existing run (what a run writes).
RUN_FILES = ("last.ckpt", "best.ckpt", "log.csv", "config.json", "stopped.json")


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    return build_parser().parse_intermixed_args(argv)


def build_parser() -> argparse.ArgumentParser:
    """The command line's parser (every option with its help)."""
    p = argparse.ArgumentParser(
        prog="python -m planedepth_train.train",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_data_args(p)
    add_schedule_args(p)
    add_method_args(p)
    return p


def add_data_args(p: argparse.ArgumentParser) -> None:
    """Preset, data, splits and the run directory."""
    p.add_argument("--config", default="tiny", help="model preset: tiny (ResNet-18) | paper (ResNet-50 + DenseASPP)")
    p.add_argument(
        "--data-root",
        required=True,
        type=Path,
        help="dataset root in the KITTI raw layout (KITTI, or planedepth_train.synth's output)",
    )
    p.add_argument(
        "--train-split",
        required=True,
        type=Path,
        help="training split file: lines 'FOLDER FRAME l|r' (monodepth2 format)",
    )
    p.add_argument(
        "--val-split",
        type=Path,
        default=None,
        help="validation split (frames with dense GT): Abs Rel in log.csv and best.ckpt; "
        "left out or empty: no validation",
    )
    p.add_argument(
        "--out", required=True, type=Path, help="run directory (config.json, last.ckpt, best.ckpt, log.csv, curves.png)"
    )


def add_schedule_args(p: argparse.ArgumentParser) -> None:
    """Stage, teacher, length of the run, resume / force and the time budget."""
    p.add_argument(
        "--stage",
        type=int,
        default=1,
        choices=[1, 2, 3],
        help="training stage: 1 (640x192 resize-crop), 2 (1280x384 finetune), 3 (self-distillation)",
    )
    p.add_argument("--teacher", default=None, help="stage 3: frozen teacher checkpoint (stage 2)")
    p.add_argument(
        "--sd-label",
        choices=list(SD_LABELS),
        default=None,
        help="stage 3 distillation label (default bilateral; docs/distillation.md)",
    )
    g = p.add_mutually_exclusive_group()
    g.add_argument("--steps", type=int, default=None, help="total optimiser steps of this stage")
    g.add_argument("--epochs", type=int, default=None, help="total epochs of this stage (instead of --steps)")
    r = p.add_mutually_exclusive_group()
    r.add_argument(
        "--resume", action="store_true", help="continue RUN_DIR/last.ckpt exactly (starts fresh when there is none yet)"
    )
    r.add_argument(
        "--force",
        action="store_true",
        help="start over in a RUN_DIR that already holds a run, replacing its log.csv and checkpoints",
    )
    p.add_argument(
        "--max-minutes",
        type=float,
        default=0.0,
        help="wall-clock budget of this invocation: checkpoint and stop after it (0 = none)",
    )


def add_method_args(p: argparse.ArgumentParser) -> None:
    """Initial weights, the method's switches (ablations, mode), the device and the overrides."""
    p.add_argument("--init-from", default=None, help="start from this checkpoint's weights (stage 2)")
    p.add_argument("--pretrained", default=None, help="torchvision ImageNet ResNet state_dict")
    p.add_argument("--vgg-weights", default=None, help="torchvision VGG19 state_dict (perceptual loss)")
    p.add_argument(
        "--photometric",
        choices=["mll", "l1"],
        default=None,
        help="photometric term: mll (the paper's mixture likelihood, default) | l1 (composite-image baseline)",
    )
    p.add_argument(
        "--planes",
        choices=["orthogonal", "vertical-only"],
        default=None,
        help="plane set: orthogonal (vertical + ground, default) | vertical-only (ablation)",
    )
    p.add_argument("--device", default="auto", help="auto | cpu | cuda")
    p.add_argument(
        "--mode",
        choices=["stereo", "mono", "ms"],
        default=None,
        help="stereo (default) | mono | ms: temporal neighbours (docs/monocular.md)",
    )
    p.add_argument(
        "overrides",
        nargs="*",
        metavar="KEY=VALUE",
        help="config field overrides, e.g. width=320 height=96 batch_size=4 lr=2e-4 (config.py)",
    )


def existing_run(out: Path) -> list[str]:
    """The run files already in `out` (empty when it is new or holds none)."""
    return [n for n in RUN_FILES if (out / n).exists()] if out.is_dir() else []


def guard_run_dir(args: argparse.Namespace) -> str | None:
    """The refusal message when `--out` already holds a run and neither --resume nor --force is
    given; None otherwise. With --force, the old best.ckpt and stopped.json are removed (main
    process) so that nothing of the previous run is left looking current."""
    found = existing_run(args.out)
    if not found or args.resume:
        return None
    if not args.force:
        return (
            f"run directory {args.out} already holds a run ({', '.join(found)}): pass --resume to "
            f"continue it, --force to start over and replace it, or choose another --out"
        )
    if os.environ.get("RANK", "0") == "0":
        for name in ("best.ckpt", "stopped.json"):
            (args.out / name).unlink(missing_ok=True)
    return None


def main(argv: list[str] | None = None, after_step: Callable[[int], None] | None = None) -> int:
    """Parse `argv`, refuse a used run directory, then train; `after_step(step)` (tests) is called
    after each optimiser step. Returns the exit status (2: a bad flag, config, split or file)."""
    args = parse_args(argv)
    refusal = guard_run_dir(args)
    if refusal:
        print(f"error: {refusal}", file=sys.stderr)
        return 2
    from .config import ConfigError
    from .data import DataError
    from .trainer import run

    try:
        return run(args, after_step)
    except (ConfigError, DataError, FileNotFoundError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
