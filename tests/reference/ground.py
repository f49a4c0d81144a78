"""Numpy reference of `planedepth eval --pred-ground --gt-ground` (the ground metrics of
planedepth_core::ground_metrics), independent of the Rust code.

Per image, over all pixels (no crop, no depth mask): P = predicted ground mask (resized to
the GT size by nearest neighbour with pixel centres), G = true ground mask; IoU, precision,
recall (1 for an empty denominator); roughness = mean over true-ground pixels whose right and
lower neighbours are ground of |grad D|, D = baseline*fx_norm*W_gt / depth, depth the f32
predicted depth of the depth protocol (tests/reference/protocol.py).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image

from . import protocol

KEYS = ("ground_iou", "ground_precision", "ground_recall", "ground_roughness", "ground_iou_pooled")


def read_mask(path: Path) -> np.ndarray:
    """bool mask from an 8-bit PNG (non-zero) or an .npy (> 0.5)."""
    if path.suffix == ".npy":
        a = np.load(path)
        return a > 0.5 if a.dtype.kind == "f" else a != 0
    return np.asarray(Image.open(path)) != 0


def find_mask(d: Path, name: str) -> Path:
    for c in (f"{name}.png", f"{name}.npy", f"{name}_ground.png", f"{name}_ground.npy"):
        if (d / c).is_file():
            return d / c
    raise FileNotFoundError(f"no ground mask for {name} in {d}")


def resize_nearest(m: np.ndarray, h: int, w: int) -> np.ndarray:
    """Nearest neighbour with pixel centres: source index floor((d + 0.5) * src / dst)."""
    rows = np.floor((np.arange(h) + 0.5) * m.shape[0] / h).astype(np.int64)
    cols = np.floor((np.arange(w) + 0.5) * m.shape[1] / w).astype(np.int64)
    return m[np.minimum(rows, m.shape[0] - 1)][:, np.minimum(cols, m.shape[1] - 1)]


def pred_disparity_px(pred: np.ndarray, gt_h: int, gt_w: int, o: protocol.Options) -> np.ndarray:
    pred = np.asarray(pred, dtype=np.float32)
    with np.errstate(divide="ignore"):
        disp = np.float32(1.0) / pred if o.pred_kind == "depth" else pred
        depth = np.float32(1.0) / protocol.resize_linear(disp, gt_h, gt_w)
    if o.pred_kind == "disparity":
        depth = depth * np.float32(o.baseline * o.fx_norm * pred.shape[1])
    with np.errstate(divide="ignore"):
        return (o.baseline * o.fx_norm * gt_w) / depth.astype(np.float64)


def _ratio(num: int, den: int) -> float:
    return 1.0 if den == 0 else num / den


def evaluate_image(pred: np.ndarray, pred_mask: np.ndarray, gt_mask: np.ndarray, o: protocol.Options) -> dict:
    h, w = gt_mask.shape
    if pred_mask.shape != gt_mask.shape:
        pred_mask = resize_nearest(pred_mask, h, w)
    inter = int(np.sum(pred_mask & gt_mask))
    n_p, n_g = int(pred_mask.sum()), int(gt_mask.sum())
    d = pred_disparity_px(pred, h, w, o)
    ok = gt_mask[:-1, :-1] & gt_mask[:-1, 1:] & gt_mask[1:, :-1]
    dx = d[:-1, 1:] - d[:-1, :-1]
    dy = d[1:, :-1] - d[:-1, :-1]
    g = np.sqrt(dx**2 + dy**2)[ok]
    return {
        "ground_iou": _ratio(inter, n_p + n_g - inter),
        "ground_precision": _ratio(inter, n_p),
        "ground_recall": _ratio(inter, n_g),
        "ground_roughness": float(g.mean()) if g.size else None,
        "counts": (n_p, n_g, inter),
    }


def summarize(per: list[dict]) -> dict:
    out = {k: float(np.mean([r[k] for r in per])) for k in KEYS[:3]}
    rough = [r["ground_roughness"] for r in per if r["ground_roughness"] is not None]
    out["ground_roughness"] = float(np.mean(rough)) if rough else None
    p, g, i = (sum(r["counts"][j] for r in per) for j in range(3))
    out["ground_iou_pooled"] = _ratio(i, p + g - i)
    return out
