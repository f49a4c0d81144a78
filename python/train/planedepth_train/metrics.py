"""The Eigen evaluation protocol in Python, once (the twin of `planedepth eval`, Rust
`core::metrics`; numpy reference in tests/reference/protocol.py).

Mask ``MIN_DEPTH < gt < MAX_DEPTH`` inside the Garg/Eigen crop (`EIGEN_CROP`, Rust
`metrics::Crop::Eigen`), optional median scaling, prediction clipped to
``[MIN_DEPTH, MAX_DEPTH]``, the seven errors. A frame with no ground-truth pixel in the mask has
no score (`None`): it is left out of the mean, as `planedepth eval --keep-going` leaves it out.
A non-finite or non-positive depth inside the mask is an error, as in `planedepth eval`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

#: Garg/Eigen crop as fractions of the GT size: rows [top, bottom), then columns [left, right).
EIGEN_CROP = (0.40810811, 0.99189189, 0.03594771, 0.96405229)
#: The evaluated depth range in metres (monodepth2 / PlaneDepth `MIN_DEPTH`, `MAX_DEPTH`).
MIN_DEPTH, MAX_DEPTH = 1e-3, 80.0


def eigen_crop(h: int, w: int) -> tuple[int, int, int, int]:
    """(row0, row1, col0, col1) of the Garg/Eigen crop of an h x w ground truth."""
    t, b, left, r = EIGEN_CROP
    return int(t * h), int(b * h), int(left * w), int(r * w)


def valid_mask(gt: np.ndarray, crop: bool = True) -> np.ndarray:
    """Evaluated pixels: MIN_DEPTH < gt < MAX_DEPTH, inside the Eigen crop unless `crop` is off."""
    mask = (gt > MIN_DEPTH) & (gt < MAX_DEPTH)
    if crop:
        r0, r1, c0, c1 = eigen_crop(*gt.shape)
        inside = np.zeros_like(mask)
        inside[r0:r1, c0:c1] = True
        mask &= inside
    return mask


def depth_errors(
    gt: np.ndarray, depth: np.ndarray, where: np.ndarray | None = None, median_scaling: bool = False
) -> dict[str, float] | None:
    """The seven Eigen errors of a depth map against GT of the same size over `valid_mask(gt)`
    (and `where`), or None when no pixel is left."""
    if gt.shape != depth.shape:
        raise ValueError(f"depth {depth.shape} and ground truth {gt.shape} differ in size")
    mask = valid_mask(gt) if where is None else valid_mask(gt) & where
    g, p = gt[mask].astype(np.float64), depth[mask].astype(np.float64)
    if g.size == 0:
        return None
    if not np.all(np.isfinite(p) & (p > 0)):
        raise ValueError("non-finite or non-positive predicted depth inside the evaluation mask")
    if median_scaling:
        p = p * (np.median(g) / np.median(p))
    p = np.clip(p, MIN_DEPTH, MAX_DEPTH)
    thresh = np.maximum(g / p, p / g)
    return {
        "abs_rel": float(np.mean(np.abs(g - p) / g)),
        "sq_rel": float(np.mean((g - p) ** 2 / g)),
        "rmse": float(np.sqrt(np.mean((g - p) ** 2))),
        "rmse_log": float(np.sqrt(np.mean((np.log(g) - np.log(p)) ** 2))),
        "a1": float(np.mean(thresh < 1.25)),
        "a2": float(np.mean(thresh < 1.25**2)),
        "a3": float(np.mean(thresh < 1.25**3)),
    }


def abs_rel(
    gt: np.ndarray, depth: np.ndarray, where: np.ndarray | None = None, median_scaling: bool = False
) -> float | None:
    """Abs Rel of `depth_errors`, or None for a frame with no evaluated pixel."""
    e = depth_errors(gt, depth, where, median_scaling)
    return None if e is None else e["abs_rel"]


def mean_score(scores: Sequence[float | None]) -> float | None:
    """Mean over the frames that have a score (None: no frame had one)."""
    kept = [s for s in scores if s is not None]
    return float(np.mean(kept)) if kept else None


def ground_counts(pred_ground: np.ndarray, gt_ground: np.ndarray) -> tuple[int, int]:
    """(intersection, union) of the predicted ground (probability > 0.5) and the true ground."""
    pred = pred_ground > 0.5
    return int((pred & gt_ground).sum()), int((pred | gt_ground).sum())
