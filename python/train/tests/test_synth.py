"""The synthetic KITTI-layout world: geometry, calib/velodyne round trip, photometry, splits."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from planedepth_train.synth import SynthConfig, generate

W, H = 320, 96
DATE = "2030_01_01"


def read_calib(path: Path) -> dict[str, np.ndarray | str]:
    """KITTI `key: values` calibration text (non-numeric values kept as text)."""
    out: dict[str, np.ndarray | str] = {}
    for line in path.read_text().splitlines():
        key, _, val = line.partition(":")
        try:
            out[key] = np.array([float(v) for v in val.split()])
        except ValueError:
            out[key] = val.strip()
    return out


def velo_to_image(root: Path) -> tuple[np.ndarray, tuple[int, int]]:
    """monodepth2 `generate_depth_map` semantics: the 3x4 velodyne -> image_02 matrix, (W, H)."""
    cam = read_calib(root / DATE / "calib_cam_to_cam.txt")
    velo = read_calib(root / DATE / "calib_velo_to_cam.txt")
    rt = np.eye(4)
    rt[:3, :3] = velo["R"].reshape(3, 3)
    rt[:3, 3] = velo["T"]
    r_rect = np.eye(4)
    r_rect[:3, :3] = cam["R_rect_00"].reshape(3, 3)
    p = cam["P_rect_02"].reshape(3, 4) @ r_rect @ rt
    w, h = cam["S_rect_02"].astype(int)
    return p, (int(w), int(h))


def sparse_depth(root: Path, bin_path: Path) -> np.ndarray:
    """Velodyne points projected like monodepth2 (depth = forward x, pixel = round(u) - 1)."""
    p, (w, h) = velo_to_image(root)
    pts = np.fromfile(bin_path, np.float32).reshape(-1, 4)
    pts = pts[pts[:, 0] >= 0]
    xyz1 = np.concatenate([pts[:, :3], np.ones((len(pts), 1), np.float32)], axis=1).astype(np.float64)
    im = xyz1 @ p.T
    im[:, :2] /= im[:, 2:3]
    u = np.round(im[:, 0]).astype(int) - 1
    v = np.round(im[:, 1]).astype(int) - 1
    z = pts[:, 0]
    ok = (u >= 0) & (v >= 0) & (u < w) & (v < h)
    depth = np.full((h, w), np.inf, np.float32)
    np.minimum.at(depth, (v[ok], u[ok]), z[ok])
    depth[~np.isfinite(depth)] = 0
    return np.maximum(depth, 0)


def drive_dir(root: Path, drive: int) -> Path:
    return root / DATE / f"{DATE}_drive_{drive:04d}_sync"


def png(path: Path) -> np.ndarray:
    with Image.open(path) as im:
        return np.array(im)


def dense(root: Path, drive: int, frame: int, cam: str = "image_02") -> np.ndarray:
    return png(drive_dir(root, drive) / "proj_depth" / "groundtruth" / cam / f"{frame:010d}.png") / 256.0


@pytest.fixture(scope="module")
def world(tmp_path_factory) -> tuple[Path, SynthConfig]:
    out = tmp_path_factory.mktemp("synth")
    cfg = SynthConfig(
        out=out,
        drives=3,
        frames=4,
        seed=3,
        width=W,
        height=H,
        cam_height_min=1.2,
        cam_height_max=1.9,
        lidar_step_deg=0.4,
        workers=1,
    )
    generate(cfg, progress=False)
    return out, cfg


def test_layout_and_calib(world):
    root, cfg = world
    cam = read_calib(root / DATE / "calib_cam_to_cam.txt")
    assert cam["calib_time"] == "01-Jan-2030 00:00:00"
    p2, p3 = cam["P_rect_02"].reshape(3, 4), cam["P_rect_03"].reshape(3, 4)
    assert p2[0, 0] == pytest.approx(721.5377 * W / 1242, rel=1e-6)
    assert -p3[0, 3] / p3[0, 0] == pytest.approx(0.54, rel=1e-6)  # baseline
    assert list(cam["S_rect_02"]) == [W, H]
    d = drive_dir(root, 1)
    for sub in (
        "image_02/data",
        "image_03/data",
        "proj_depth/groundtruth/image_02",
        "proj_depth/groundtruth/image_03",
        "ground_mask/image_02",
        "class_id/image_02",
    ):
        files = sorted((d / sub).glob("*.png"))
        assert [f.name for f in files] == [f"{i:010d}.png" for i in range(cfg.frames)], sub
    assert png(d / "image_02/data/0000000000.png").shape == (H, W, 3)
    depth = png(d / "proj_depth/groundtruth/image_02/0000000000.png")
    assert depth.dtype == np.uint16 and depth.shape == (H, W)
    assert (depth == 0).mean() > 0.02  # sky
    assert (np.fromfile(d / "velodyne_points/data/0000000000.bin", np.float32).size % 4) == 0
    poses = np.loadtxt(d / "poses.txt").reshape(-1, 3, 4)
    assert poses.shape[0] == cfg.frames
    np.testing.assert_allclose(poses[0], np.eye(4)[:3], atol=1e-12)
    fwd = poses[1:, 2, 3] - poses[:-1, 2, 3]  # camera z = forward
    assert np.all(fwd > cfg.speed_min / cfg.fps * 0.8)


def test_velodyne_reproduces_dense_depth(world):
    root, cfg = world
    rel = []
    for drive in range(1, cfg.drives + 1):
        for frame in range(cfg.frames):
            bin_path = drive_dir(root, drive) / "velodyne_points" / "data" / f"{frame:010d}.bin"
            sp = sparse_depth(root, bin_path)
            gt = dense(root, drive, frame)
            m = (sp > 0) & (gt > 0)
            assert m.sum() > 1500
            rel.append(np.abs(sp[m] - gt[m]) / gt[m])
    rel = np.concatenate(rel)
    assert np.median(rel) < 0.01
    assert np.mean(rel < 0.05) > 0.9


def test_export_gt_matches(world, planedepth_bin, tmp_path):
    import subprocess

    root, cfg = world
    split = root / "splits" / "test_files.txt"
    out = tmp_path / "gt"
    r = subprocess.run(
        [str(planedepth_bin), "export-gt", "--kitti-root", str(root), "--split", str(split), "--out", str(out)],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr
    lines = split.read_text().split("\n")[:-1]
    assert len(lines) > 0
    for i, line in enumerate(lines):
        folder, frame, _ = line.split()
        drive = int(folder[-9:-5])
        got = np.load(out / f"{i:06d}.npy")
        ref = sparse_depth(root, drive_dir(root, drive) / "velodyne_points/data" / f"{int(frame):010d}.bin")
        assert got.shape == ref.shape
        assert np.mean(np.abs(got - ref) > 1e-4) < 1e-3
        gt = dense(root, drive, int(frame))
        m = (got > 0) & (gt > 0)
        assert np.median(np.abs(got[m] - gt[m]) / gt[m]) < 0.01


def _warp_error(left: np.ndarray, right: np.ndarray, disp: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-pixel mean abs error of right sampled at x - disp (bilinear) vs left, and of no warp."""
    h, w = disp.shape
    x = np.arange(w)[None, :] - disp
    ok = (disp > 0) & (x >= 0) & (x <= w - 1)
    x0 = np.clip(np.floor(x).astype(int), 0, w - 2)
    a = np.clip(x - x0, 0, 1)[..., None]
    rows = np.arange(h)[:, None]
    warped = right[rows, x0] * (1 - a) + right[rows, x0 + 1] * a
    return np.abs(warped - left).mean(-1)[ok], np.abs(right - left).mean(-1)[ok]


def test_true_disparity_warp_is_photometrically_consistent(world):
    root, cfg = world
    f = cfg.fx
    for drive, frame in ((1, 0), (2, 3)):
        d = drive_dir(root, drive)
        left = png(d / f"image_02/data/{frame:010d}.png").astype(np.float64)
        right = png(d / f"image_03/data/{frame:010d}.png").astype(np.float64)
        z = dense(root, drive, frame)
        disp = np.where(z > 0, f * cfg.baseline / np.maximum(z, 1e-6), 0.0)
        e_warp, e_none = _warp_error(left, right, disp)
        # the median warped error is at the sensor-noise level (sigma 1.5 per image);
        # the mean also carries occlusions and anti-aliased edges
        assert np.median(e_warp) < 2.5, np.median(e_warp)
        assert np.median(e_warp) < 0.35 * np.median(e_none)
        assert e_warp.mean() < 0.35 * e_none.mean(), (e_warp.mean(), e_none.mean())


def test_ground_mask_gives_camera_height(world):
    root, cfg = world
    p = read_calib(root / DATE / "calib_cam_to_cam.txt")["P_rect_02"].reshape(3, 4)
    f, cx, cy = p[0, 0], p[0, 2], p[1, 2]
    heights = []
    for drive in range(1, cfg.drives + 1):
        meta = json.loads((drive_dir(root, drive) / "synth_meta.json").read_text())
        for frame in range(cfg.frames):
            mask = png(drive_dir(root, drive) / "ground_mask/image_02" / f"{frame:010d}.png")
            z = dense(root, drive, frame)
            v, u = np.nonzero((mask == 255) & (z > 0) & (z < 40))
            assert len(v) > 500
            assert v.min() + 1 > cy - 5  # the road is below the horizon (bumping moves it a bit)
            zz = z[v, u]
            pts = np.stack([(u + 1 - cx) / f * zz, (v + 1 - cy) / f * zz, zz], axis=1)
            c = pts.mean(0)
            normal = np.linalg.svd(pts - c, full_matrices=False)[2][-1]
            h = abs(normal @ c)
            assert abs(normal[1]) > np.cos(np.deg2rad(3))  # the road normal is ~ camera up
            assert h == pytest.approx(meta["frames"][frame]["height"], abs=0.005)
            heights.append(h)
    assert min(heights) > cfg.cam_height_min - 0.01 and max(heights) < cfg.cam_height_max + 0.01


def test_flat_road_depth_is_analytic(tmp_path):
    """With no bumping, road depth on row v is exactly f h / (v + 1 - cy)."""
    cfg = SynthConfig(
        out=tmp_path,
        drives=2,
        frames=3,
        seed=9,
        width=W,
        height=H,
        pitch_jitter_deg=0.0,
        roll_jitter_deg=0.0,
        lidar="none",
        workers=1,
    )
    generate(cfg, progress=False)
    meta = json.loads((drive_dir(tmp_path, 1) / "synth_meta.json").read_text())
    f, cy = cfg.fx, (H + 1) / 2
    z = dense(tmp_path, 1, 2)
    mask = png(drive_dir(tmp_path, 1) / "ground_mask/image_02/0000000002.png") == 255
    v, u = np.nonzero(mask & (z > 0))
    expect = f * meta["camera_height"] / (v + 1 - cy)
    np.testing.assert_allclose(z[v, u], expect, atol=0.5 / 256 + 1e-6, rtol=1e-5)
    assert not (drive_dir(tmp_path, 1) / "velodyne_points").exists()


def _digest(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def test_deterministic_by_seed(tmp_path):
    kw = dict(drives=2, frames=3, width=96, height=48, lidar_step_deg=1.0)
    a, b, c = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    generate(SynthConfig(out=a, seed=5, workers=1, **kw), progress=False)
    generate(SynthConfig(out=b, seed=5, workers=2, **kw), progress=False)
    generate(SynthConfig(out=c, seed=6, workers=1, **kw), progress=False)
    da, db, dc = _digest(a), _digest(b), _digest(c)
    ja, jb = json.loads(da.pop("synth_config.json")), json.loads(db.pop("synth_config.json"))
    ja.pop("out"), ja.pop("workers"), jb.pop("out"), jb.pop("workers")
    assert ja == jb
    assert da == db
    img = f"{DATE}/{DATE}_drive_0001_sync/image_02/data/0000000000.png"
    assert da[img] != dc[img]


SPLIT_LINE = re.compile(r"^(\d{4}_\d{2}_\d{2})/(\1_drive_(\d{4})_sync) (\d+) ([lr])$")


def test_split_files(world):
    root, cfg = world
    drives: dict[str, set[int]] = {}
    for name in ("train", "val", "test"):
        lines = (root / "splits" / f"{name}_files.txt").read_text().splitlines()
        drives[name] = set()
        for line in lines:
            m = SPLIT_LINE.match(line)
            assert m, line
            frame, side = int(m.group(4)), m.group(5)
            assert 1 <= frame <= cfg.frames - 2
            cam = "image_02" if side == "l" else "image_03"
            assert (root / m.group(1) / m.group(2) / cam / "data" / f"{frame:010d}.png").exists()
            drives[name].add(int(m.group(3)))
    assert drives["test"] == {3}
    assert drives["train"] and not (drives["train"] & drives["test"])
    assert not (drives["val"] & drives["test"])


def test_cli_rejects_bad_options(capsys):
    from planedepth_train.synth.config import parse_args

    with pytest.raises(SystemExit) as e:
        parse_args(["--out", "/tmp/x", "--drives", "1"])
    assert e.value.code == 2
    assert "--drives must be >= 2" in capsys.readouterr().err
    cfg = parse_args(["--out", "/tmp/x", "--drives", "3", "--width", "640", "--height", "192"])
    assert cfg.fx == pytest.approx(721.5377 * 640 / 1242)


def test_export_gt_improved_reads_the_dense_depth(world, planedepth_bin, tmp_path):
    import subprocess

    root, cfg = world
    split = root / "splits" / "val_files.txt"
    if not split.read_text().strip():
        split = root / "splits" / "train_files.txt"
    out = tmp_path / "gt.npz"
    r = subprocess.run(
        [
            str(planedepth_bin),
            "export-gt",
            "--kitti-root",
            str(root),
            "--split",
            str(split),
            "--out",
            str(out),
            "--source",
            "improved",
        ],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr
    got = np.load(out)
    for i, line in enumerate(split.read_text().splitlines()):
        folder, frame, side = line.split()
        cam = "image_02" if side == "l" else "image_03"
        ref = dense(root, int(folder[-9:-5]), int(frame), cam)
        np.testing.assert_allclose(got[f"{i:06d}"], ref, rtol=1e-6)


def test_poses_reproject_consecutive_frames(world):
    """Frame t warped into frame t-1 with its depth and the written poses matches photometrically
    (poses.txt maps camera-02 coordinates of frame i to those of frame 0)."""
    root, cfg = world
    p = read_calib(root / DATE / "calib_cam_to_cam.txt")["P_rect_02"].reshape(3, 4)
    k = p[:, :3]
    d = drive_dir(root, 2)
    poses = np.loadtxt(d / "poses.txt").reshape(-1, 3, 4)
    t4 = np.tile(np.eye(4), (len(poses), 1, 1))
    t4[:, :3, :] = poses
    for t in (1, 3):
        target = png(d / f"image_02/data/{t:010d}.png").astype(np.float64)
        source = png(d / f"image_02/data/{t - 1:010d}.png").astype(np.float64)
        z = dense(root, 2, t)
        v, u = np.nonzero(z > 0)
        pix = np.stack([u + 1.0, v + 1.0, np.ones_like(u, float)])  # P's 1-based pixels
        cam = np.linalg.inv(k) @ pix * z[v, u]
        rel = np.linalg.inv(t4[t - 1]) @ t4[t]  # frame t camera -> frame t-1 camera
        src = k @ (rel[:3, :3] @ cam + rel[:3, 3:4])
        us, vs = src[0] / src[2] - 1.0, src[1] / src[2] - 1.0
        ok = (src[2] > 0) & (us >= 0) & (us <= W - 1) & (vs >= 0) & (vs <= H - 1)
        ui, vi = np.round(us[ok]).astype(int), np.round(vs[ok]).astype(int)
        e_warp = np.abs(source[vi, ui] - target[v[ok], u[ok]]).mean(-1)
        e_none = np.abs(source[v[ok], u[ok]] - target[v[ok], u[ok]]).mean(-1)
        assert ok.mean() > 0.8
        assert np.median(e_warp) < 0.5 * np.median(e_none), (np.median(e_warp), np.median(e_none))
        assert np.median(e_warp) < 4.0
