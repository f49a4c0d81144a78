"""A tiny KITTI-layout stereo set for the training tests (`tests.reference.toy_stereo`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from PIL import Image

from planedepth_train.data import SIDES, resize_image


def write_toy_stereo(
    root: str | Path, n_frames: int = 2, height: int = 48, width: int = 120, disparity: int = 4, seed: int = 0
) -> Path:
    """Write a tiny KITTI-layout stereo set for tests; returns the split file.

    Left: smooth random texture; right: the left shifted by `disparity` px (x_r = x_l - d, so the
    right pixel x samples the left at x + d), with a dense GT PNG of the matching depth at the
    frame's own width (B f_x W / d).
    """
    root = Path(root)
    rng = np.random.default_rng(seed)
    drive = "2011_01_01/2011_01_01_drive_0001_sync"
    lines = []
    for f in range(n_frames):
        coarse = rng.random((height // 4 + 2, (width + disparity) // 4 + 2, 3)).astype(np.float32)
        big = torch.from_numpy(coarse).permute(2, 0, 1)[None]
        tex = resize_image(big, height, width + disparity)[0].permute(1, 2, 0).numpy()
        left, right = tex[:, :width], tex[:, disparity : disparity + width]
        for side, img in (("l", left), ("r", right)):
            d = root / drive / SIDES[side] / "data"
            d.mkdir(parents=True, exist_ok=True)
            Image.fromarray((img * 255 + 0.5).astype(np.uint8)).save(d / f"{f:010d}.png")
        depth = 0.54 * 0.58 * width / disparity
        g = root / drive / "proj_depth" / "groundtruth" / "image_02"
        g.mkdir(parents=True, exist_ok=True)
        Image.fromarray(np.full((height, width), int(depth * 256), dtype=np.uint16)).save(g / f"{f:010d}.png")
        lines.append(f"{drive} {f} l")
    split = root / "toy_files.txt"
    split.write_text("\n".join(lines) + "\n")
    return split
