"""The one configuration object of the synthetic world, with its command-line overrides."""

from __future__ import annotations

import argparse
import os
from dataclasses import dataclass, fields
from pathlib import Path

#: KITTI's rectified focal length (P_rect_02[0,0] of 2011_09_26) at the full width of 1242 px.
KITTI_FX_1242 = 721.5377


@dataclass(frozen=True)
class SynthConfig:
    """Everything that determines a generated world (same config + seed = same bytes)."""

    out: Path
    drives: int = 4
    frames: int = 100
    seed: int = 0
    width: int = 1242
    height: int = 375
    fx_at_1242: float = KITTI_FX_1242
    baseline: float = 0.54
    cam_height_min: float = 1.65
    cam_height_max: float = 1.65
    pitch_jitter_deg: float = 0.3
    roll_jitter_deg: float = 0.2
    speed_min: float = 6.0
    speed_max: float = 11.0
    fps: float = 10.0
    lidar: str = "all"
    lidar_step_deg: float = 0.18
    lidar_range: float = 120.0
    lidar_noise: float = 0.0
    noise_sigma: float = 1.5
    test_drives: int = 0
    val_fraction: float = 0.1
    date: str = "2030_01_01"
    workers: int = 0
    png_level: int = 1

    @property
    def fx(self) -> float:
        """Focal length in pixels at this width (square pixels: fy = fx)."""
        return self.fx_at_1242 * self.width / 1242.0

    @property
    def n_test_drives(self) -> int:
        """Drives reserved for the test split (the last ones); at least one."""
        if self.test_drives > 0:
            return self.test_drives
        return max(1, round(self.drives / 5))

    def has_lidar(self, drive: int) -> bool:
        """Whether velodyne scans are simulated and written for this (1-based) drive."""
        is_test = drive > self.drives - self.n_test_drives
        return self.lidar == "all" or (self.lidar == "test" and is_test)

    @property
    def n_workers(self) -> int:
        """Worker processes (0 = min(2, cpu count))."""
        return self.workers if self.workers > 0 else min(2, os.cpu_count() or 1)

    def validate(self) -> None:
        """Raise ValueError naming the first inconsistent option."""
        if self.drives < 2:
            raise ValueError("--drives must be >= 2 (test drives are disjoint from train drives)")
        if self.n_test_drives >= self.drives:
            raise ValueError(f"--test-drives {self.n_test_drives} leaves no train drive")
        if self.frames < 3:
            raise ValueError("--frames must be >= 3 (monocular neighbours need frame +-1)")
        if self.width < 32 or self.height < 16:
            raise ValueError("--width/--height too small (min 32x16)")
        if not 0.5 <= self.cam_height_min <= self.cam_height_max <= 3.0:
            raise ValueError("need 0.5 <= --cam-height-min <= --cam-height-max <= 3.0")
        if self.speed_min <= 0 or self.speed_max < self.speed_min:
            raise ValueError("need 0 < --speed-min <= --speed-max")
        if not 0.0 <= self.val_fraction < 1.0:
            raise ValueError("--val-fraction must be in [0, 1)")
        if self.fps <= 0 or self.baseline <= 0 or self.lidar_range <= 0 or self.fx_at_1242 <= 0:
            raise ValueError("--fps, --baseline, --lidar-range and --fx-at-1242 must be positive")
        if self.noise_sigma < 0 or self.lidar_noise < 0:
            raise ValueError("--noise-sigma and --lidar-noise must be >= 0")
        if not 0 <= self.png_level <= 9:
            raise ValueError("--png-level must be in 0..9")
        if self.lidar not in ("all", "test", "none"):
            raise ValueError("--lidar must be all, test or none")
        if not 0.01 <= self.lidar_step_deg <= 10.0:
            raise ValueError("--lidar-step-deg must be in [0.01, 10]")
        if len(self.date) != 10 or self.date[4] != "_" or self.date[7] != "_":
            raise ValueError("--date must look like YYYY_MM_DD")


_HELP = {
    "out": "output root (KITTI raw layout is written below it)",
    "drives": "number of drives (the last ones form the test split)",
    "frames": "frames per drive",
    "seed": "random seed (same seed and options = identical files)",
    "width": "image width in pixels (fx scales with it)",
    "height": "image height in pixels",
    "fx_at_1242": "focal length in pixels at width 1242",
    "baseline": "stereo baseline in metres",
    "cam_height_min": "lowest camera height above the road (m), drawn per drive",
    "cam_height_max": "highest camera height above the road (m), drawn per drive",
    "pitch_jitter_deg": "std of the per-frame pitch bumping (degrees)",
    "roll_jitter_deg": "std of the per-frame roll bumping (degrees)",
    "speed_min": "slowest mean ego speed (m/s)",
    "speed_max": "fastest mean ego speed (m/s)",
    "fps": "frame rate (Hz)",
    "lidar": "which drives get velodyne scans: all, test (test drives only) or none",
    "lidar_step_deg": "azimuth step of the simulated 64-beam scan (degrees)",
    "lidar_range": "maximum lidar range (m)",
    "lidar_noise": "std of Gaussian lidar range noise (m)",
    "noise_sigma": "std of the image sensor noise (8-bit grey levels)",
    "test_drives": "drives in the test split (0 = max(1, drives/5))",
    "val_fraction": "fraction of train-drive frames listed in val_files.txt",
    "date": "KITTI date folder name",
    "workers": "worker processes (0 = min(2, cpu count))",
    "png_level": "PNG compression: 0 RGB stored (fastest, largest), 1 fast (fdeflate, default), 2-9 deflate level",
}


def parse_args(argv: list[str] | None = None) -> SynthConfig:
    """Build a SynthConfig from command-line arguments (every field is an option)."""
    p = argparse.ArgumentParser(
        prog="python -m planedepth_train.synth",
        description="Generate a synthetic KITTI-layout stereo world with exact depth.",
    )
    for f in fields(SynthConfig):
        flag = "--" + f.name.replace("_", "-")
        if f.name == "out":
            p.add_argument(flag, type=Path, required=True, help=_HELP[f.name])
        else:
            kind = type(f.default)
            p.add_argument(flag, type=kind, default=f.default, help=f"{_HELP[f.name]} (default {f.default})")
    ns = p.parse_args(argv)
    cfg = SynthConfig(**{f.name: getattr(ns, f.name) for f in fields(SynthConfig)})
    try:
        cfg.validate()
    except ValueError as e:
        p.error(str(e))
    return cfg
