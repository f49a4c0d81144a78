"""Frame rendering and the whole-world generation loop (parallel over frames, deterministic)."""

from __future__ import annotations

import json
import multiprocessing as mp
from dataclasses import asdict
from functools import lru_cache
from pathlib import Path

import numpy as np
from tqdm import tqdm

from . import kitti_writer as W
from . import scene as S
from .camera import View, render_view, view_rays
from .config import SynthConfig
from .lidar import LidarGrid, scan
from .rig import T_VELO_TO_CAM, Intrinsics, cam_rotation
from .shading import native_scene

VELO_ABOVE_CAM = float(-T_VELO_TO_CAM[1])
_LUT = (np.clip(np.linspace(0.0, 1.0, 4096) * 1.2, 0.0, 1.0) ** (1 / 1.6) * 255.0).astype(np.float32)
_LUT_ROUND = _LUT + np.float32(0.5)  # + 0.5: the final cast to uint8 truncates


def ground_mask(cls: np.ndarray) -> np.ndarray:
    """uint8 mask: 255 road (incl. markings), 128 sidewalk, 64 terrain, 0 elsewhere (kerb faces too)."""
    lut = np.zeros(256, np.uint8)
    lut[[S.ROAD, S.LANE]] = 255
    lut[S.SIDEWALK] = 128
    lut[S.TERRAIN] = 64
    return lut[cls]


def depth_png(depth: np.ndarray) -> np.ndarray:
    """KITTI improved-GT encoding: uint16 round(Z * 256), 0 = none (sky, or beyond 255.99 m)."""
    v = np.multiply(depth, np.float32(256.0), dtype=np.float32)  # exact: a power of two
    np.rint(v, out=v)
    np.copyto(v, np.float32(0.0), where=~(v <= 65535))  # beyond 255.99 m (and inf / nan): none
    return v.astype(np.uint16)


@lru_cache(maxsize=1)
def _gauss_table() -> np.ndarray:
    """A fixed table of standard normal samples; frames read it at a random offset (fast)."""
    return np.random.default_rng(20240613).standard_normal(1 << 22, dtype=np.float32)


@lru_cache(maxsize=2)
def _scaled_gauss_table(sigma: float) -> np.ndarray:
    return _gauss_table() * np.float32(sigma)


def to_uint8(rgb: np.ndarray, sigma: float, rng: np.random.Generator, gain: np.ndarray | None = None) -> np.ndarray:
    """Tone-map linear RGB (times the per-channel gain) to 8 bits and add Gaussian sensor
    noise (sigma grey levels)."""
    scale = np.float32(4095.0) * (np.ones(3, np.float32) if gain is None else np.asarray(gain, np.float32))
    q = np.empty(rgb.shape, np.float32)
    for c in range(3):  # per channel (rgb may be a strided view): broadcasting over the length-3 axis is slow
        np.multiply(rgb[..., c], scale[c], out=q[..., c])
    np.clip(q, np.float32(0.0), np.float32(4095.0), out=q)
    img = _LUT_ROUND.take(q.astype(np.intp))
    if sigma > 0:
        n = img.size
        table = _scaled_gauss_table(float(sigma))
        if n < table.size // 2:
            start = int(rng.integers(0, table.size - n))
            img += table[start : start + n].reshape(img.shape)
        else:
            img += rng.standard_normal(img.shape, dtype=np.float32) * np.float32(sigma)
    np.clip(img, np.float32(0.0), np.float32(255.0), out=img)
    return img.astype(np.uint8)


class Renderer:
    """Per-process renderer: rays, lidar grid and a cache of drive scenes (with their compiled
    form for the ray caster and shader)."""

    def __init__(self, cfg: SynthConfig):
        self.cfg = cfg
        self.k = Intrinsics.from_config(cfg)
        self.rays = self.k.pixel_rays()
        self.ray_len = np.sqrt((self.rays * self.rays).sum(-1)).astype(np.float32)
        self.lidar = LidarGrid(cfg.lidar_step_deg)
        self.scenes: dict[int, tuple[S.Scene, object]] = {}

    def scene(self, drive: int) -> S.Scene:
        """The (cached) scene of a drive."""
        return self._scenes(drive)[0]

    def _scenes(self, drive: int) -> tuple[S.Scene, object]:
        """The (cached) scene of a drive and its compiled form."""
        if drive not in self.scenes:
            sc = S.build_scene(self.cfg, drive)
            self.scenes = {drive: (sc, native_scene(sc))}
        return self.scenes[drive]

    def render(self, drive: int, frame: int) -> tuple[View, View, np.ndarray | None, dict]:
        """Left view, right view, velodyne points (None without lidar) and pose info of a frame."""
        cfg = self.cfg
        sc, nsc = self._scenes(drive)
        t = frame / cfg.fps
        lo, hi = sc.boxes_at(t)
        r_wr, c_left, ang = sc.traj.rig_pose(t)
        r_wc = cam_rotation(r_wr)
        c_right = c_left + r_wr @ np.array([0.0, -cfg.baseline, 0.0])
        c_velo = c_left + r_wr @ np.array([0.0, 0.0, VELO_ABOVE_CAM])
        lt = sc.light
        gain = float(
            1.0
            + 0.03 * np.sin(lt["gain_w"][0] * t + lt["gain_phase"][0])
            + 0.015 * np.sin(lt["gain_w"][1] * t + lt["gain_phase"][1])
        )
        rays = view_rays(r_wc, self.rays, self.ray_len)  # both cameras have the same rotation
        left = render_view(sc, nsc, lo, hi, c_left, r_wc, self.k, gain, rays)
        right = render_view(sc, nsc, lo, hi, c_right, r_wc, self.k, gain * float(lt["stereo_gain"]), rays)
        rng = np.random.default_rng(np.random.SeedSequence([cfg.seed, drive, frame, 7]))
        velo = None
        if cfg.has_lidar(drive):
            velo = scan(self.lidar, sc, nsc, lo, hi, c_velo, r_wr, cfg.lidar_range, cfg.lidar_noise, rng)
        t_wc = np.eye(4)
        t_wc[:3, :3], t_wc[:3, 3] = r_wc, c_left
        info = {
            "frame": frame,
            "time": t,
            "height": float(c_left[2]),
            "gain": gain,
            **ang,
            "T_world_cam02": t_wc.tolist(),
        }
        return left, right, velo, info

    def write(self, drive: int, frame: int) -> dict:
        """Render one frame and write all of its files; returns its pose info."""
        cfg = self.cfg
        left, right, velo, info = self.render(drive, frame)
        rng = np.random.default_rng(np.random.SeedSequence([cfg.seed, drive, frame, 11]))
        d = cfg.out / cfg.date / W.drive_name(cfg.date, drive)
        name = W.frame_name(frame)
        lvl = cfg.png_level
        for cam, view in (("image_02", left), ("image_03", right)):
            W.write_png(d / cam / "data" / f"{name}.png", to_uint8(view.rgb, cfg.noise_sigma, rng, view.gain), lvl)
            W.write_png(d / "proj_depth" / "groundtruth" / cam / f"{name}.png", depth_png(view.depth), lvl)
            W.write_png(d / "ground_mask" / cam / f"{name}.png", ground_mask(view.cls), lvl)
            W.write_png(d / "class_id" / cam / f"{name}.png", view.cls, lvl)
        if velo is not None:
            W.write_bin(d / "velodyne_points" / "data" / f"{name}.bin", velo)
        info["drive"] = drive
        info["n_velodyne"] = 0 if velo is None else int(len(velo))
        return info


_WORKER: Renderer | None = None


def _init_worker(cfg: SynthConfig) -> None:
    global _WORKER
    _WORKER = Renderer(cfg)


def _work(task: tuple[int, int]) -> dict:
    assert _WORKER is not None
    return _WORKER.write(*task)


def _timestamp(t: float) -> str:
    s = 12 * 3600 + t
    return f"2030-01-01 {int(s // 3600):02d}:{int(s % 3600 // 60):02d}:{s % 60:012.9f}"


def write_drive_meta(cfg: SynthConfig, drive: int, infos: list[dict]) -> None:
    """poses.txt (cam 02 -> cam 02 of frame 0, KITTI odometry style), timestamps, meta JSON."""
    d = cfg.out / cfg.date / W.drive_name(cfg.date, drive)
    t0 = np.array(infos[0]["T_world_cam02"])
    inv0 = np.linalg.inv(t0)
    W.write_text(d / "poses.txt", "".join(W.pose_line(inv0 @ np.array(i["T_world_cam02"])) + "\n" for i in infos))
    stamps = "".join(_timestamp(i["time"]) + "\n" for i in infos)
    for sub in ("image_02", "image_03") + (("velodyne_points",) if cfg.has_lidar(drive) else ()):
        W.write_text(d / sub / "timestamps.txt", stamps)
    sc = S.build_scene(cfg, drive)
    meta = {
        "drive": drive,
        "camera_height": sc.traj.height,
        "speed": sc.traj.speed,
        "road": asdict(sc.road),
        "classes": S.CLASS_NAMES,
        "frames": infos,
    }
    W.write_text(d / "synth_meta.json", json.dumps(meta, indent=1))


def write_splits(cfg: SynthConfig) -> dict[str, list[str]]:
    """train/val/test split files; test drives are the last ones, disjoint from train/val."""
    rng = np.random.default_rng(np.random.SeedSequence([cfg.seed, 0, 3]))
    n_test = cfg.n_test_drives
    inner = np.arange(1, cfg.frames - 1)  # frames with both monocular neighbours
    splits: dict[str, list[str]] = {"train": [], "val": [], "test": []}
    for drive in range(1, cfg.drives + 1):
        if drive > cfg.drives - n_test:
            splits["test"] += W.split_lines(cfg.date, drive, inner, ["l"] * len(inner))
            continue
        is_val = rng.random(len(inner)) < cfg.val_fraction
        sides = np.where(rng.random(len(inner)) < 0.5, "l", "r")
        splits["train"] += W.split_lines(cfg.date, drive, inner[~is_val], sides[~is_val])
        splits["val"] += W.split_lines(cfg.date, drive, inner[is_val], sides[is_val])
    for name, lines in splits.items():
        W.write_text(cfg.out / "splits" / f"{name}_files.txt", "".join(ln + "\n" for ln in lines))
    return splits


def generate(cfg: SynthConfig, progress: bool = True) -> dict[int, list[dict]]:
    """Write the whole world below cfg.out; returns the per-drive frame infos."""
    cfg.validate()
    k = Intrinsics.from_config(cfg)
    W.write_calib(cfg.out / cfg.date, k, cfg.baseline)
    tasks = [(d, f) for d in range(1, cfg.drives + 1) for f in range(cfg.frames)]
    infos: dict[int, list[dict]] = {d: [] for d in range(1, cfg.drives + 1)}
    bar = tqdm(total=len(tasks), unit="frame", disable=not progress, desc="synth")
    if cfg.n_workers <= 1:
        _init_worker(cfg)
        results = map(_work, tasks)
        for info in results:
            infos[info["drive"]].append(info)
            bar.update()
    else:
        ctx = mp.get_context("spawn")  # no inherited threads or state: safe beside torch
        with ctx.Pool(cfg.n_workers, initializer=_init_worker, initargs=(cfg,)) as pool:
            for info in pool.imap_unordered(_work, tasks, chunksize=4):
                infos[info["drive"]].append(info)
                bar.update()
    bar.close()
    for d, lst in infos.items():
        lst.sort(key=lambda i: i["frame"])
        write_drive_meta(cfg, d, lst)
    write_splits(cfg)
    conf = {k2: (str(v) if isinstance(v, Path) else v) for k2, v in asdict(cfg).items()}
    conf["intrinsics"] = {"f": k.f, "cx": k.cx, "cy": k.cy, "pixel_convention": "P_rect 1-based"}
    conf["classes"] = S.CLASS_NAMES
    W.write_text(cfg.out / "synth_config.json", json.dumps(conf, indent=1))
    return infos
