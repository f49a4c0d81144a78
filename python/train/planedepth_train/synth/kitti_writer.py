"""Writers for the KITTI raw layout: calibration text files, PNGs, velodyne bins, splits.

Every file is written to a temporary name beside its destination and renamed into place,
so an interrupted run never leaves a truncated file under its final name.
"""

from __future__ import annotations

import os
import struct
import zlib
from pathlib import Path

import numpy as np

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


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(data, zlib.crc32(kind)))


def encode_png(arr: np.ndarray, level: int) -> bytes:
    """PNG bytes of a uint8 (H, W) / (H, W, 3) or uint16 (H, W) array (one IDAT chunk).

    Scanlines are filtered in numpy with one fixed filter for the whole image (PNG filter
    1 "Sub" for RGB, 2 "Up" for single-channel maps), then deflated by zlib. Single-channel
    maps (depth, masks, class ids; mostly flat) always use normal deflate, at level
    max(level, 1). RGB: level 0 stores it unfiltered (fastest, 1.4 MB at 1242x375), level 1
    (the default) uses Huffman-only coding (sensor noise leaves no long matches, so this is
    about as small as LZ77 and several times faster), levels 2-9 normal deflate."""
    if arr.dtype not in (np.uint8, np.uint16) or arr.ndim not in (2, 3) or (arr.ndim == 3 and arr.shape[2] != 3):
        raise TypeError(f"PNG arrays must be uint8/uint16 (H, W) or uint8 (H, W, 3), got {arr.dtype} {arr.shape}")
    h, w = arr.shape[:2]
    rgb = arr.ndim == 3
    if rgb and arr.dtype != np.uint8:
        raise TypeError("RGB PNG arrays must be uint8")
    rows = np.ascontiguousarray(arr, arr.dtype.newbyteorder(">")).view(np.uint8).reshape(h, -1)
    bpp = 3 if rgb else arr.itemsize
    raw = np.empty((h, rows.shape[1] + 1), np.uint8)
    if rgb and level == 0:
        raw[:, 0] = 0
        raw[:, 1:] = rows
    elif rgb:
        raw[:, 0] = 1  # Sub: byte minus the same channel of the pixel to the left
        raw[:, 1:bpp + 1] = rows[:, :bpp]
        np.subtract(rows[:, bpp:], rows[:, :-bpp], out=raw[:, bpp + 1:])
    else:
        raw[:, 0] = 2  # Up: byte minus the byte above
        raw[0, 1:] = rows[0]
        np.subtract(rows[1:], rows[:-1], out=raw[1:, 1:])
    strategy = zlib.Z_HUFFMAN_ONLY if (rgb and level == 1) else zlib.Z_DEFAULT_STRATEGY
    comp = zlib.compressobj(level if rgb else max(level, 1), zlib.DEFLATED, 15, 9, strategy)
    data = comp.compress(raw.data) + comp.flush()
    depth, colour = (8, 2) if rgb else (8 * arr.itemsize, 0)
    ihdr = struct.pack(">IIBBBBB", w, h, depth, colour, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", ihdr) + _chunk(b"IDAT", data) + _chunk(b"IEND", b"")


def write_png(path: Path, arr: np.ndarray, level: int) -> None:
    """Atomically write a uint8 (H, W) / (H, W, 3) or uint16 (H, W) array as PNG."""
    try:
        data = encode_png(arr, level)
    except TypeError as e:
        raise TypeError(f"{path}: {e}") from None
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
    return "\n".join([
        f"calib_time: {CALIB_TIME}",
        f"R: {_fmt(R_VELO_TO_CAM)}",
        f"T: {_fmt(T_VELO_TO_CAM)}",
        "delta_f: 0.000000e+00 0.000000e+00",
        "delta_c: 0.000000e+00 0.000000e+00",
    ]) + "\n"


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
