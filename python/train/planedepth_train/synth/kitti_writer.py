"""Writers for the KITTI raw layout: calibration text files, PNGs, velodyne bins, splits.

Every file is written to a temporary name beside its destination and renamed into place,
so an interrupted run never leaves a truncated file under its final name.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .raycast import native
from .rig import R_VELO_TO_CAM, T_VELO_TO_CAM, Intrinsics

CALIB_TIME = "01-Jan-2030 00:00:00"


def _atomic(path: Path, write) -> None:
    """Call write(tmp_path) then rename tmp_path to path."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def write_text(path: Path, text: str) -> None:
    """Atomically write a text file."""
    _atomic(path, lambda p: p.write_text(text))


def encode_png(arr: np.ndarray, level: int) -> bytes:
    """PNG bytes of a uint8 (H, W) / (H, W, 3) or uint16 (H, W) array, encoded by the
    compiled core (``planedepth_synth.encode_png``, the ``png`` crate; Paeth filter).

    level 0 stores RGB images uncompressed and unfiltered (fastest, 1.4 MB at 1242x375),
    1 (the default) uses fdeflate's ultra-fast coder, 2-9 deflate at that level (much
    slower, hardly smaller on noisy images). Single-channel maps (depth, masks, class ids;
    mostly flat) use level max(level, 1). Any layout or byte order is accepted (copied to
    a native C-contiguous array if needed); TypeError for another dtype or number of
    dimensions, ValueError for another shape or level."""
    arr = np.asarray(arr)
    if arr.dtype.kind == "u" and arr.itemsize in (1, 2):
        arr = np.ascontiguousarray(arr, np.uint8 if arr.itemsize == 1 else np.uint16)
    return native().encode_png(arr, level)


def write_png(path: Path, arr: np.ndarray, level: int) -> None:
    """Atomically write a uint8 (H, W) / (H, W, 3) or uint16 (H, W) array as PNG."""
    try:
        data = encode_png(arr, level)
    except (TypeError, ValueError) as e:
        raise type(e)(f"{path}: {e}") from None
    _atomic(path, lambda p: p.write_bytes(data))


def write_bin(path: Path, pts: np.ndarray) -> None:
    """Atomically write float32 x 4 velodyne points."""
    _atomic(path, lambda p: np.ascontiguousarray(pts, np.float32).tofile(p))


def _fmt(values) -> str:
    return " ".join(f"{v:.6e}" for v in np.asarray(values, np.float64).ravel())


def cam_to_cam_text(k: Intrinsics, baseline: float) -> str:
    """calib_cam_to_cam.txt for cameras 00..03 (00/02 = left, 01/03 = right, all rectified).

    Unlike real KITTI, camera 02 coincides with the rectified reference camera 00, so
    P_rect_02 has no translation and P_rect_03 has -f * baseline."""
    size = [k.width, k.height]
    kmat = [k.f, 0, k.cx - 1.0, 0, k.f, k.cy - 1.0, 0, 0, 1]
    lines = [f"calib_time: {CALIB_TIME}", "corner_dist: 9.950000e-02"]
    for cam in range(4):
        right = cam % 2 == 1
        tx = -k.f * baseline if right else 0.0
        lines += [
            f"S_{cam:02d}: {_fmt(size)}",
            f"K_{cam:02d}: {_fmt(kmat)}",
            f"D_{cam:02d}: {_fmt([0, 0, 0, 0, 0])}",
            f"R_{cam:02d}: {_fmt(np.eye(3))}",
            f"T_{cam:02d}: {_fmt([-baseline if right else 0.0, 0, 0])}",
            f"S_rect_{cam:02d}: {_fmt(size)}",
            f"R_rect_{cam:02d}: {_fmt(np.eye(3))}",
            f"P_rect_{cam:02d}: {_fmt(k.p_rect(tx))}",
        ]
    return "\n".join(lines) + "\n"


def velo_to_cam_text() -> str:
    """calib_velo_to_cam.txt: p_cam = R p_velo + T."""
    return (
        "\n".join(
            [
                f"calib_time: {CALIB_TIME}",
                f"R: {_fmt(R_VELO_TO_CAM)}",
                f"T: {_fmt(T_VELO_TO_CAM)}",
                "delta_f: 0.000000e+00 0.000000e+00",
                "delta_c: 0.000000e+00 0.000000e+00",
            ]
        )
        + "\n"
    )


def imu_to_velo_text() -> str:
    """calib_imu_to_velo.txt (identity rotation; the synthetic world has no IMU data)."""
    return f"calib_time: {CALIB_TIME}\nR: {_fmt(np.eye(3))}\nT: {_fmt([0, 0, 0])}\n"


def write_calib(date_dir: Path, k: Intrinsics, baseline: float) -> None:
    """The three calibration files of a KITTI date folder."""
    write_text(date_dir / "calib_cam_to_cam.txt", cam_to_cam_text(k, baseline))
    write_text(date_dir / "calib_velo_to_cam.txt", velo_to_cam_text())
    write_text(date_dir / "calib_imu_to_velo.txt", imu_to_velo_text())


def frame_name(i: int) -> str:
    """KITTI's zero-padded frame file stem."""
    return f"{i:010d}"


def drive_name(date: str, drive: int) -> str:
    """KITTI's drive folder name, e.g. 2030_01_01_drive_0001_sync."""
    return f"{date}_drive_{drive:04d}_sync"


def pose_line(t: np.ndarray) -> str:
    """One line of a KITTI odometry pose file: the top 3x4 of a 4x4, row-major."""
    return " ".join(f"{v:.9e}" for v in t[:3].ravel())


def split_lines(date: str, drive: int, frames, sides) -> list[str]:
    """Split lines `date/drive frame side`."""
    return [f"{date}/{drive_name(date, drive)} {f} {s}" for f, s in zip(frames, sides)]
