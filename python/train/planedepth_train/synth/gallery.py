"""Small picture gallery of a generated world: left, right, coloured depth, ground mask.

`python -m planedepth_train.synth.gallery --root DIR --out docs/img/synth --frames 1:5 2:20`
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from PIL import Image

from .kitti_writer import drive_name, frame_name


def colour_depth(depth: np.ndarray, near: float = 3.0) -> np.ndarray:
    """uint8 RGB of inverse depth (sqrt of near / Z) with matplotlib's magma, as monodepth-style
    disparity pictures: near = bright, far = dark, sky (0 = no depth) black."""
    from matplotlib import colormaps

    inv = np.where(depth > 0, near / np.maximum(depth, 1e-6), 0.0)
    rgb = (colormaps["magma"](np.sqrt(np.clip(inv, 0.0, 1.0)))[..., :3] * 255).astype(np.uint8)
    rgb[depth <= 0] = 0
    return rgb


def export(root: Path, out: Path, picks: list[tuple[int, int]], scale: float = 0.5) -> list[Path]:
    """Write `d<drive>_f<frame>_{left,right,depth,ground}.png` (downscaled) for each pick."""
    conf = json.loads((root / "synth_config.json").read_text())
    date = conf["date"]
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for drive, frame in picks:
        d = root / date / drive_name(date, drive)
        name = frame_name(frame) + ".png"
        with Image.open(d / "proj_depth" / "groundtruth" / "image_02" / name) as im:
            depth = np.array(im) / 256.0
        with Image.open(d / "ground_mask" / "image_02" / name) as im:
            mask = np.array(im)
        panels = {
            "left": Image.open(d / "image_02" / "data" / name).convert("RGB"),
            "right": Image.open(d / "image_03" / "data" / name).convert("RGB"),
            "depth": Image.fromarray(colour_depth(depth)),
            "ground": Image.fromarray(mask),
        }
        for key, img in panels.items():
            size = (round(img.width * scale), round(img.height * scale))
            resample = Image.Resampling.NEAREST if key == "ground" else Image.Resampling.LANCZOS
            path = out / f"d{drive}_f{frame}_{key}.png"
            img.resize(size, resample).save(path, optimize=True)
            written.append(path)
    return written


def main(argv: list[str] | None = None) -> int:
    """CLI entry point."""
    p = argparse.ArgumentParser(prog="python -m planedepth_train.synth.gallery")
    p.add_argument("--root", type=Path, required=True, help="a world written by planedepth_train.synth")
    p.add_argument("--out", type=Path, required=True, help="output folder for the PNGs")
    p.add_argument("--frames", nargs="+", default=["1:5"], help="drive:frame picks")
    p.add_argument("--scale", type=float, default=0.5, help="downscale factor")
    a = p.parse_args(argv)
    picks = [tuple(int(v) for v in s.split(":")) for s in a.frames]
    files = export(a.root, a.out, picks, a.scale)  # type: ignore[arg-type]
    total = sum(f.stat().st_size for f in files)
    print(f"wrote {len(files)} pictures ({total / 1e6:.2f} MB) to {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
