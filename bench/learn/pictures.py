"""Side-by-side pictures of bench/learn: image | predicted depth | ground overlay | true ground.

One PNG per (variant, frame): the left test image, infer's colormapped disparity, the image with
the predicted ground mask tinted green, and the world's true ground mask tinted the same way.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image


def overlay(img: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Image with the mask's pixels blended 50 % towards green."""
    out = img.astype(np.float32).copy()
    m = mask > 0
    out[m] = 0.5 * out[m] + 0.5 * np.array([40.0, 220.0, 60.0])
    return out.clip(0, 255).astype(np.uint8)


def panel(image: Path, stem: Path, true_ground: Path) -> np.ndarray:
    img = np.asarray(Image.open(image).convert("RGB"))
    # infer's colour picture is the depth in the top-left corner with a legend strip below: keep
    # the depth only, so that the panels line up
    color = np.asarray(Image.open(str(stem) + "_color.png").convert("RGB"))[: img.shape[0], : img.shape[1]]
    pred = np.asarray(Image.open(str(stem) + "_ground.png").convert("L"))
    gt = np.asarray(Image.open(true_ground).convert("L"))
    gap = np.full((img.shape[0], 4, 3), 255, np.uint8)
    return np.concatenate([img, gap, color, gap, overlay(img, pred), gap, overlay(img, gt)], axis=1)


def write(
    out_dir: Path,
    name: str,
    images: list[Path],
    stems: list[Path],
    grounds: list[Path],
    picks: list[int],
    scale: float = 0.5,
) -> list[Path]:
    """Writes `<name>_<k>.png` for the picked split indices; returns the paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for k in picks:
        if k >= len(stems):
            continue
        p = panel(images[k], stems[k], grounds[k])
        im = Image.fromarray(p)
        im = im.resize((int(im.width * scale), int(im.height * scale)), Image.Resampling.BILINEAR)
        dst = out_dir / f"{name}_{k}.png"
        im.save(dst, optimize=True)
        paths.append(dst)
    return paths
