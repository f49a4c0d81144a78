"""Numpy reference of the Eigen depth evaluation (monodepth2 `evaluate_depth.py`,
PlaneDepth `evaluate_depth_HR.py`), mirroring the float32/float64 split of the Rust code.

Per image: resize the prediction's disparity to the GT size (cv2 INTER_LINEAR), depth =
1/disp (x baseline*fx_norm*W for pixel disparities), mask = min < gt < max (+ Eigen crop),
optional median scaling, clip to [min, max], compute_errors; mean over images.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

METRICS = ("abs_rel", "sq_rel", "rmse", "rmse_log", "a1", "a2", "a3")


def _taps(src: int, dst: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """cv2 INTER_LINEAR source indices and weights along one axis (pixel centres aligned)."""
    scale = 1.0 / (dst / src)
    f = (np.arange(dst, dtype=np.float64) + 0.5) * scale - 0.5
    s = np.floor(f)
    w = (f - s).astype(np.float32)
    i0 = s.astype(np.int64)
    low = i0 < 0
    i0[low], w[low] = 0, 0.0
    high = i0 >= src - 1
    i0[high], w[high] = src - 1, 0.0
    i1 = np.minimum(i0 + 1, src - 1)
    return i0, i1, w


def _lerp(p: np.ndarray, q: np.ndarray, w: np.ndarray) -> np.ndarray:
    with np.errstate(invalid="ignore", over="ignore"):
        mixed = p * (np.float32(1.0) - w) + q * w
    return np.where(w == 0, p, mixed).astype(np.float32)


def resize_linear(img: np.ndarray, height: int, width: int) -> np.ndarray:
    """`cv2.resize(img, (width, height))` (INTER_LINEAR) for a float32 2-D array."""
    img = np.asarray(img, dtype=np.float32)
    x0, x1, wx = _taps(img.shape[1], width)
    y0, y1, wy = _taps(img.shape[0], height)
    h = _lerp(img[:, x0], img[:, x1], wx[None, :])
    return _lerp(h[y0], h[y1], wy[:, None])


def eigen_crop(h: int, w: int) -> tuple[int, int, int, int]:
    c = np.array([0.40810811 * h, 0.99189189 * h, 0.03594771 * w, 0.96405229 * w]).astype(np.int32)
    return int(c[0]), int(c[1]), int(c[2]), int(c[3])


def compute_errors(gt: np.ndarray, pred: np.ndarray) -> dict[str, float]:
    thresh = np.maximum(gt / pred, pred / gt)
    return {
        "abs_rel": float(np.mean(np.abs(gt - pred) / gt)),
        "sq_rel": float(np.mean((gt - pred) ** 2 / gt)),
        "rmse": float(np.sqrt(np.mean((gt - pred) ** 2))),
        "rmse_log": float(np.sqrt(np.mean((np.log(gt) - np.log(pred)) ** 2))),
        "a1": float(np.mean(thresh < 1.25)),
        "a2": float(np.mean(thresh < 1.25**2)),
        "a3": float(np.mean(thresh < 1.25**3)),
    }


@dataclass
class Options:
    pred_kind: str = "depth"
    crop: str = "eigen"
    min_depth: float = 1e-3
    max_depth: float = 80.0
    median_scaling: bool = False
    baseline: float = 0.54
    fx_norm: float = 0.58


def evaluate_image(gt: np.ndarray, pred: np.ndarray, o: Options, name: str = "") -> dict[str, float]:
    """Errors of one image plus `n_pixels` and `scale`; raises ValueError on bad predictions."""
    gt_h, gt_w = gt.shape
    pred = np.asarray(pred, dtype=np.float32)
    with np.errstate(divide="ignore"):
        disp = np.float32(1.0) / pred if o.pred_kind == "depth" else pred
        disp = resize_linear(disp, gt_h, gt_w)
        depth = np.float32(1.0) / disp
    if o.pred_kind == "disparity":
        depth = depth * np.float32(o.baseline * o.fx_norm * pred.shape[1])
    g64 = gt.astype(np.float64)
    mask = (g64 > o.min_depth) & (g64 < o.max_depth)
    if o.crop == "eigen":
        r0, r1, c0, c1 = eigen_crop(gt_h, gt_w)
        crop = np.zeros_like(mask)
        crop[r0:r1, c0:c1] = True
        mask &= crop
    g, p = g64[mask], depth[mask].astype(np.float64)
    if g.size == 0:
        raise ValueError(f"{name}: no ground-truth pixel inside the evaluation mask")
    if not np.all(np.isfinite(p) & (p > 0)):
        raise ValueError(f"{name}: non-finite or non-positive prediction inside the mask")
    scale = float(np.median(g) / np.median(p)) if o.median_scaling else 1.0
    p = np.clip(p * scale, o.min_depth, o.max_depth)
    out = compute_errors(g, p)
    out["n_pixels"] = int(g.size)
    out["scale"] = scale
    return out


def evaluate(gts: dict[str, np.ndarray], preds: dict[str, np.ndarray], o: Options) -> dict[str, float]:
    """Mean errors over images matched by name (the `--json` document of `planedepth eval`)."""
    if set(gts) != set(preds):
        raise ValueError("ground truth and predictions do not match by name")
    per = [evaluate_image(gts[k], preds[k], o, k) for k in sorted(gts)]
    out = {m: float(np.mean([r[m] for r in per])) for m in METRICS}
    out["n_images"] = len(per)
    out["n_pixels"] = int(sum(r["n_pixels"] for r in per))
    return out
