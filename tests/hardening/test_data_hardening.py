"""`planedepth export-gt`, `eval` and `planes` on hostile inputs: FIFOs, absurd calibration
sizes and numbers, empty scans, byte-order marks, full disks and stale temporaries."""

from __future__ import annotations

import os
import struct
from pathlib import Path

import numpy as np
import pytest

from tests.hardening.harness import assert_clean_failure, leftovers, outputs

DRIVE = "2011_09_26/2011_09_26_drive_0001_sync"
CAM = {
    "S_rect_02": "6.400000e+01 3.200000e+01",
    "R_rect_00": "1 0 0 0 1 0 0 0 1",
    "P_rect_02": "40 0 32 0 0 40 16 0 0 0 1 0",
}


def scan(n: int = 300) -> bytes:
    t = np.arange(n, dtype=np.float32) * 0.61
    pts = np.stack([5 + np.abs(np.sin(t * 1.3)) * 40, np.cos(t) * 8, np.sin(t) * 3, np.full(n, 0.5)], 1)
    return pts.astype("<f4").tobytes()


def tree(root: Path, **cam: str) -> Path:
    """A two-frame KITTI tree under `root` (calibration keys replaced by `cam`); returns the
    split file."""
    date = root / "2011_09_26"
    data = root / DRIVE / "velodyne_points" / "data"
    data.mkdir(parents=True)
    keys = {**CAM, **cam}
    (date / "calib_cam_to_cam.txt").write_text("".join(f"{k}: {v}\n" for k, v in keys.items()))
    (date / "calib_velo_to_cam.txt").write_text("R: 0 -1 0 0 0 -1 1 0 0\nT: 0 0 0\n")
    for f in (3, 7):
        (data / f"{f:010}.bin").write_bytes(scan())
    split = root / "split.txt"
    split.write_text(f"{DRIVE} 3 l\n{DRIVE} 7 l\n")
    return split


def export(run, root: Path, split: Path, out: Path, *args: str, **kw):
    return run("export-gt", "--kitti-root", root, "--split", split, "--out", out, *args, **kw)


def test_fifo_velodyne_scan_is_refused(run, tmp_path: Path) -> None:
    split = tree(tmp_path)
    bin7 = tmp_path / DRIVE / "velodyne_points" / "data" / "0000000007.bin"
    bin7.unlink()
    os.mkfifo(bin7)
    out = tmp_path / "gt"
    assert_clean_failure(export(run, tmp_path, split, out, timeout=30), str(bin7), "FIFO")
    assert not out.exists() and leftovers(tmp_path) == []


@pytest.mark.parametrize(
    "key,value,fragment",
    [
        ("S_rect_02", "65535 65535", "S_rect_02"),
        ("S_rect_02", "0 0", "S_rect_02"),
        ("P_rect_02", "1e999 0 32 0 0 40 16 0 0 0 1 0", "P_rect_02"),
    ],
)
def test_absurd_calibration_is_refused(run, tmp_path: Path, key: str, value: str, fragment: str) -> None:
    split = tree(tmp_path, **{key: value})
    out = tmp_path / "gt.npz"
    r = export(run, tmp_path, split, out, timeout=30)
    assert_clean_failure(r, "calib_cam_to_cam.txt", fragment)
    assert not out.exists() and leftovers(tmp_path) == []


def test_empty_scan_warns_and_bom_split_is_read(run, tmp_path: Path) -> None:
    split = tree(tmp_path)
    empty = tmp_path / DRIVE / "velodyne_points" / "data" / "0000000003.bin"
    empty.write_bytes(b"")
    split.write_bytes(b"\xef\xbb\xbf" + split.read_bytes())
    out = tmp_path / "gt"
    r = export(run, tmp_path, split, out)
    assert r.code == 0, r.stderr
    assert f"warning: {empty}: " in r.stderr and "0 bytes" in r.stderr, r.stderr
    assert outputs(out) == ["000000.npy", "000001.npy"]
    assert not np.load(out / "000000.npy").any() and np.load(out / "000001.npy").any()


def test_full_disk_while_writing_npz_is_one_clean_message(run, tmp_path: Path) -> None:
    split = tree(tmp_path)
    out = tmp_path / "gt.npz"
    r = export(run, tmp_path, split, out, file_kib=1)
    assert_clean_failure(r, str(out), "File too large")
    assert r.stderr.splitlines() == [r.stderr.strip()] and r.stderr.startswith("error: "), r.stderr
    assert "ZipWriter" not in r.stderr
    assert not out.exists() and leftovers(tmp_path) == []


def test_stale_temporary_folder_of_a_killed_export_is_removed(run, tmp_path: Path) -> None:
    split = tree(tmp_path)
    stale = tmp_path / ".pdtmp.4000000000.0"
    (stale / "x").mkdir(parents=True)
    out = tmp_path / "gt"
    assert export(run, tmp_path, split, out).code == 0
    assert not stale.exists() and outputs(out) == ["000000.npy", "000001.npy"]


def npy_header(shape: tuple[int, ...]) -> bytes:
    head = f"{{'descr': '<f4', 'fortran_order': False, 'shape': {shape}, }}".encode()
    head += b" " * (-(len(head) + 11) % 64) + b"\n"
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(head)) + head


def test_eval_refuses_fifos_and_huge_headers(run, tmp_path: Path) -> None:
    gt, pred = tmp_path / "gt", tmp_path / "pred"
    gt.mkdir()
    pred.mkdir()
    for d in (gt, pred):
        np.save(d / "b.npy", np.full((4, 6), 10, np.float32))
    np.save(gt / "a.npy", np.full((4, 6), 10, np.float32))
    os.mkfifo(pred / "a.npy")
    r = run("eval", "--gt", gt, "--pred", pred, "--crop", "none", timeout=30)
    assert_clean_failure(r, str(pred / "a.npy"), "FIFO")
    (pred / "a.npy").unlink()
    (pred / "a.npy").write_bytes(npy_header((100000, 100000)) + bytes(64))
    r = run("eval", "--gt", gt, "--pred", pred, "--crop", "none", timeout=30)
    assert_clean_failure(r, "a.npy")


@pytest.mark.parametrize(
    "flag,value",
    [
        ("--crop-y", "1e300"),
        ("--crop-scale", "1e-300"),
        ("--crop-scale", "0"),
        ("--crop-x", "nan"),
    ],
)
def test_planes_refuses_absurd_crops(run, flag: str, value: str) -> None:
    r = run("planes", "--width", "64", "--height", "32", flag, value)
    assert_clean_failure(r, flag, code=2)
    assert r.stdout == ""


def test_eval_names_a_non_utf8_prediction(run, tmp_path: Path) -> None:
    gt, pred = tmp_path / "gt", tmp_path / "pred"
    gt.mkdir()
    pred.mkdir()
    np.save(gt / "a.npy", np.full((4, 6), 10, np.float32))
    np.save(pred / "a.npy", np.full((4, 6), 10, np.float32))
    (pred / os.fsdecode(b"b\xff.npy")).write_bytes((pred / "a.npy").read_bytes())
    r = run("eval", "--gt", gt, "--pred", pred, "--crop", "none")
    assert_clean_failure(r, "the file name is not UTF-8")
