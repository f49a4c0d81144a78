"""Timing stand-ins that do the work the way the official scripts do it, for bench/eval.

The correctness reference (`tests/reference`) is tuned numpy: `np.minimum.at` for colliding
points and a numpy bilinear resize. The official scripts spend their time differently:

- monodepth2 `kitti_utils.generate_depth_map` (used by `export_gt_depth.py`): homogeneous
  points through one `np.dot` with the 3x4 matrix, then a Python `collections.Counter` over
  the `sub2ind` linear indices and, for every index that occurs more than once, an
  `np.where` over all points to keep the smallest depth. Its map is float64; the exporter
  stores it as float32. This module keeps that structure (and its `sub2ind`, see
  docs/evaluation.md), so its maps can differ from ours in the first and last column.
- `evaluate_depth.py` / `evaluate_depth_HR.py`: `cv2.resize` (OpenCV, multi-threaded C++),
  then boolean masks and numpy metrics. The numpy resize of the reference is about 25x
  slower than `cv2.resize`, so the eval timing here uses OpenCV when it is installed.
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np

from tests.reference import protocol


def _calib(path: Path) -> dict[str, np.ndarray]:
    """`read_calib_file`: every line `key: numbers` whose values parse as floats."""
    out: dict[str, np.ndarray] = {}
    for line in Path(path).read_text().splitlines():
        key, _, value = line.partition(":")
        try:
            out[key] = np.array([float(x) for x in value.split()])
        except ValueError:
            pass
    return out


def depth_map_counter_loop(calib_dir: Path, velo_path: Path, cam: int = 2) -> np.ndarray:
    """monodepth2's `generate_depth_map(..., vel_depth=True)` work pattern, float32 result."""
    c2c = _calib(Path(calib_dir) / "calib_cam_to_cam.txt")
    v2c = _calib(Path(calib_dir) / "calib_velo_to_cam.txt")
    velo_to_cam = np.eye(4)
    velo_to_cam[:3, :3] = v2c["R"].reshape(3, 3)
    velo_to_cam[:3, 3] = v2c["T"]
    rect = np.eye(4)
    rect[:3, :3] = c2c["R_rect_00"].reshape(3, 3)
    p_velo2im = c2c[f"P_rect_0{cam}"].reshape(3, 4) @ rect @ velo_to_cam
    h, w = (int(v) for v in c2c[f"S_rect_0{cam}"][::-1].astype(np.int32))

    pts = np.fromfile(velo_path, dtype=np.float32).reshape(-1, 4)
    pts[:, 3] = 1.0
    pts = pts[pts[:, 0] >= 0]
    im = np.dot(p_velo2im, pts.T).T
    im[:, :2] /= im[:, 2:3]
    im[:, 2] = pts[:, 0]
    im[:, :2] = np.round(im[:, :2]) - 1
    ok = (im[:, 0] >= 0) & (im[:, 1] >= 0) & (im[:, 0] < w) & (im[:, 1] < h)
    im = im[ok]
    depth = np.zeros((h, w))
    rows, cols = im[:, 1].astype(int), im[:, 0].astype(int)
    depth[rows, cols] = im[:, 2]
    linear = im[:, 1] * (w - 1) + im[:, 0] - 1  # monodepth2's sub2ind
    for idx, count in Counter(linear).items():
        if count > 1:
            same = np.where(linear == idx)[0]
            depth[rows[same[0]], cols[same[0]]] = im[same, 2].min()
    depth[depth < 0] = 0
    return depth.astype(np.float32)


def evaluate_image_cv2(cv2, gt: np.ndarray, pred_disp: np.ndarray, o) -> dict[str, float]:
    """One image of the stereo disparity evaluation, with `cv2.resize` as in the scripts."""
    gt_h, gt_w = gt.shape
    disp = cv2.resize(pred_disp, (gt_w, gt_h))
    depth = (np.float32(1.0) / disp) * np.float32(o.baseline * o.fx_norm * pred_disp.shape[1])
    mask = (gt > o.min_depth) & (gt < o.max_depth)
    r0, r1, c0, c1 = protocol.eigen_crop(gt_h, gt_w)
    crop = np.zeros(mask.shape)
    crop[r0:r1, c0:c1] = 1
    mask = np.logical_and(mask, crop)
    g, p = gt[mask].astype(np.float64), depth[mask].astype(np.float64)
    p[p < o.min_depth] = o.min_depth
    p[p > o.max_depth] = o.max_depth
    out = protocol.compute_errors(g, p)
    out["n_pixels"] = int(g.size)
    return out
