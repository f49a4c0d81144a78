"""Numpy reference of monodepth2's `read_calib_file` and
`generate_depth_map(calib_dir, velo_filename, cam, vel_depth=True)`, with duplicate pixels
resolved by `np.minimum.at` (the smallest depth wins) instead of the original Python loop."""

from __future__ import annotations

from pathlib import Path

import numpy as np

FLOAT_CHARS = set("0123456789.e+- ")


def read_calib_file(path: Path) -> dict[str, object]:
    data: dict[str, object] = {}
    for line in Path(path).read_text().splitlines():
        if not line.strip():
            continue
        key, value = line.split(":", 1)
        value = value.strip()
        data[key.strip()] = value
        if value and FLOAT_CHARS.issuperset(value):
            try:
                data[key.strip()] = np.array([float(v) for v in value.split()])
            except ValueError:
                pass
    return data


def _matmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Small matrix product summed left to right (k ascending), like the Rust code."""
    out = np.zeros((a.shape[0], b.shape[1]))
    for i in range(a.shape[0]):
        for j in range(b.shape[1]):
            s = 0.0
            for k in range(a.shape[1]):
                s = s + a[i, k] * b[k, j]
            out[i, j] = s
    return out


def projection(cam2cam: dict, velo2cam: dict, cam: int = 2) -> tuple[np.ndarray, int, int]:
    v2c = np.eye(4)
    v2c[:3, :3] = np.asarray(velo2cam["R"]).reshape(3, 3)
    v2c[:3, 3] = np.asarray(velo2cam["T"])
    rect = np.eye(4)
    rect[:3, :3] = np.asarray(cam2cam["R_rect_00"]).reshape(3, 3)
    p_rect = np.asarray(cam2cam[f"P_rect_0{cam}"]).reshape(3, 4)
    w, h = np.asarray(cam2cam[f"S_rect_0{cam}"]).astype(np.int32)
    return _matmul(_matmul(p_rect, rect), v2c), int(w), int(h)


def generate_depth_map(calib_dir: Path, velo_path: Path, cam: int = 2) -> np.ndarray:
    cam2cam = read_calib_file(Path(calib_dir) / "calib_cam_to_cam.txt")
    velo2cam = read_calib_file(Path(calib_dir) / "calib_velo_to_cam.txt")
    m, w, h = projection(cam2cam, velo2cam, cam)
    velo = np.fromfile(velo_path, dtype=np.float32).reshape(-1, 4)
    velo = velo[velo[:, 0] >= 0]
    x, y, z = (velo[:, i].astype(np.float64) for i in range(3))
    rows = [m[i, 0] * x + m[i, 1] * y + m[i, 2] * z + m[i, 3] * 1.0 for i in range(3)]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.round(rows[0] / rows[2]) - 1
        v = np.round(rows[1] / rows[2]) - 1
    ok = (u >= 0) & (v >= 0) & (u < w) & (v < h)
    depth = np.full((h, w), np.inf, dtype=np.float32)
    np.minimum.at(depth, (v[ok].astype(np.int64), u[ok].astype(np.int64)), velo[ok, 0])
    depth[np.isinf(depth) | (depth < 0)] = 0
    return depth
