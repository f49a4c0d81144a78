"""Writes a fake KITTI raw tree (calibration, velodyne scans, split list, improved-GT PNGs)
and synthetic predictions, for the eval tests and bench/eval. All numbers are synthetic."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image

from . import gt as ref_gt

CAM_TO_CAM = """calib_time: 09-Jan-2012 13:57:47
corner_dist: 9.950000e-02
S_rect_00: {w:.6e} {h:.6e}
R_rect_00: {rrect}
P_rect_00: {p0}
S_rect_02: {w:.6e} {h:.6e}
R_rect_02: 1.0 0.0 0.0 0.0 1.0 0.0 0.0 0.0 1.0
P_rect_02: {p2}
S_rect_03: {w:.6e} {h:.6e}
P_rect_03: {p3}
"""

VELO_TO_CAM = """calib_time: 15-Mar-2012 11:37:16
R: {r}
T: {t}
delta_f: 0.000000e+00 0.000000e+00
"""


def _fmt(a: np.ndarray) -> str:
    return " ".join(f"{v:.6e}" for v in np.asarray(a).ravel())


def write_calib(date_dir: Path, width: int, height: int, rng: np.random.Generator) -> None:
    """Synthetic calibration: a KITTI-like rectified camera (focal ~ 0.58 W) and a
    velodyne mounted ~0.27 m behind it with small random rotations."""
    f = 0.581 * width + rng.uniform(-2, 2)
    cx, cy = width / 2 + rng.uniform(-10, 10), height / 2 + rng.uniform(-15, 5)

    def p(tx: float) -> np.ndarray:
        return np.array([[f, 0, cx, tx * f], [0, f, cy, 0.2], [0, 0, 1, 0.003]])

    a = rng.uniform(-0.01, 0.01, 3)
    rot = np.array([[1, -a[2], a[1]], [a[2], 1, -a[0]], [-a[1], a[0], 1]])
    velo_axes = np.array([[0, -1, 0], [0, 0, -1], [1, 0, 0]], dtype=np.float64)
    date_dir.mkdir(parents=True, exist_ok=True)
    (date_dir / "calib_cam_to_cam.txt").write_text(
        CAM_TO_CAM.format(
            w=width,
            h=height,
            rrect=_fmt(np.eye(3) + rng.uniform(-0.005, 0.005, (3, 3))),
            p0=_fmt(p(0.0)),
            p2=_fmt(p(0.06)),
            p3=_fmt(p(-0.47)),
        )
    )
    (date_dir / "calib_velo_to_cam.txt").write_text(
        VELO_TO_CAM.format(r=_fmt(rot @ velo_axes), t=_fmt([-0.004, -0.076, -0.272]))
    )


def velodyne_scan(n_points: int, rng: np.random.Generator) -> np.ndarray:
    """A 64-ring scan: rays hit the ground (1.73 m below) or a wall at 4-90 m; a few
    points are exactly on the duplicate-prone far range; all azimuths (half are behind)."""
    elev = np.deg2rad(rng.uniform(-24.8, 2.0, n_points))
    azim = rng.uniform(-np.pi, np.pi, n_points)
    wall = rng.uniform(4.0, 90.0, n_points)
    ground = np.where(elev < -1e-3, 1.73 / np.sin(-np.minimum(elev, -1e-3)), np.inf)
    r = np.minimum(wall, ground)
    pts = np.empty((n_points, 4), dtype=np.float32)
    pts[:, 0] = r * np.cos(elev) * np.cos(azim)
    pts[:, 1] = r * np.cos(elev) * np.sin(azim)
    pts[:, 2] = r * np.sin(elev)
    pts[:, 3] = rng.uniform(0, 1, n_points)
    return pts


def write_fake_kitti(
    root: Path,
    n_frames: int,
    n_points: int,
    width: int = 1242,
    height: int = 375,
    seed: int = 0,
    improved_dir: str | None = "improved/train",
    png_scale: float = 256.0,
) -> Path:
    """Writes `root/<date>/...` for two dates and returns the split file path."""
    rng = np.random.default_rng(seed)
    dates = ["2011_09_26", "2011_09_30"]
    for d in dates:
        write_calib(root / d, width, height, rng)
    lines = []
    for i in range(n_frames):
        date = dates[i % 2]
        drive = f"{date}_drive_{1 + i % 3:04d}_sync"
        frame = 5 * i + 3
        vdir = root / date / drive / "velodyne_points" / "data"
        vdir.mkdir(parents=True, exist_ok=True)
        velodyne_scan(n_points, rng).tofile(vdir / f"{frame:010d}.bin")
        fr = f"{frame:010d}" if i % 2 else str(frame)
        lines.append(f"{date}/{drive} {fr} l")
        if improved_dir is not None:
            depth = ref_gt.generate_depth_map(root / date, vdir / f"{frame:010d}.bin")
            png = np.round(depth.astype(np.float64) * png_scale).clip(0, 65535).astype(np.uint16)
            pdir = root / improved_dir / drive / "proj_depth" / "groundtruth" / "image_02"
            pdir.mkdir(parents=True, exist_ok=True)
            Image.fromarray(png).save(pdir / f"{frame:010d}.png")
    split = root / "test_files.txt"
    split.write_text("\n".join(lines) + "\n")
    return split


def synthetic_prediction(gt: np.ndarray, width: int, height: int, kind: str, seed: int) -> np.ndarray:
    """A positive prediction at `height x width`: a smooth scene-like depth field with noise,
    as metres (`depth`) or pixel disparity at `width` (`disparity`)."""
    rng = np.random.default_rng(seed)
    rows = np.linspace(0, 1, height, dtype=np.float64)[:, None]
    cols = np.linspace(-1, 1, width, dtype=np.float64)[None, :]
    depth = 2.0 + 60.0 * np.exp(-4.0 * rows) * (1.0 + 0.2 * cols**2)
    depth *= np.exp(rng.normal(0.0, 0.15, (height, width)))
    if kind == "depth":
        return depth.astype(np.float32)
    return (0.54 * 0.58 * width / depth).astype(np.float32)
