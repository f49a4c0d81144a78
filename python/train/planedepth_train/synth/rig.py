"""The stereo rig: intrinsics, velodyne mounting and the ego trajectory (per-frame poses).

World frame: X along the road, Y to the left, Z up, road surface at Z = 0.
Rig frame (= velodyne axes): x forward, y left, z up, origin at the left camera centre.
Camera frame (KITTI): x right, y down, z forward.

Pixel convention: ``P_rect_02`` uses the 1-based pixel coordinates of the KITTI devkit /
monodepth2 (``pixel = round(u) - 1``), so array pixel (row j, col i) is the ray through
(u, v) = (i + 1, j + 1). The principal point sits at the exact image centre, ((W-1)/2, (H-1)/2)
in 0-based array coordinates, i.e. cx = (W+1)/2 in P.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import SynthConfig

#: velodyne axes (x fwd, y left, z up) -> camera axes (x right, y down, z fwd); KITTI's R.
R_VELO_TO_CAM = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])
#: velodyne origin in camera coordinates: 8 cm above the cameras (KITTI: 1.73 m vs 1.65 m).
T_VELO_TO_CAM = np.array([0.0, -0.08, 0.0])


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics in P_rect's 1-based pixel convention."""

    f: float
    cx: float
    cy: float
    width: int
    height: int

    @staticmethod
    def from_config(cfg: SynthConfig) -> Intrinsics:
        """KITTI-like focal length scaled with the width, centred principal point."""
        return Intrinsics(cfg.fx, (cfg.width + 1) / 2.0, (cfg.height + 1) / 2.0, cfg.width, cfg.height)

    def p_rect(self, tx: float = 0.0) -> np.ndarray:
        """3x4 rectified projection matrix; tx = -f * baseline for the right camera."""
        return np.array([[self.f, 0.0, self.cx, tx], [0.0, self.f, self.cy, 0.0], [0.0, 0.0, 1.0, 0.0]])

    def pixel_rays(self) -> np.ndarray:
        """(H, W, 3) float32 camera-frame directions with z = 1 (so ray parameter = depth Z)."""
        u = (np.arange(self.width, dtype=np.float64) + 1.0 - self.cx) / self.f
        v = (np.arange(self.height, dtype=np.float64) + 1.0 - self.cy) / self.f
        d = np.empty((self.height, self.width, 3), np.float32)
        d[..., 0] = u[None, :]
        d[..., 1] = v[:, None]
        d[..., 2] = 1.0
        return d


def rot_x(a: float) -> np.ndarray:
    """Rotation about +x by a radians."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a: float) -> np.ndarray:
    """Rotation about +y by a radians."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a: float) -> np.ndarray:
    """Rotation about +z by a radians."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class Trajectory:
    """Smooth ego motion along the road, evaluated in closed form per frame (no state)."""

    speed: float
    speed_amp: float
    speed_w: float
    speed_phase: float
    lane_y: float
    wobble_amp: float
    wobble_w: float
    wobble_phase: float
    height: float
    pitch_std: float
    roll_std: float
    bump_w: np.ndarray  # (2, 3) angular frequencies for pitch / roll
    bump_phase: np.ndarray  # (2, 3)

    @staticmethod
    def sample(cfg: SynthConfig, rng: np.random.Generator, lane_y: float) -> Trajectory:
        """Draw one drive's motion: mean speed, speed wave, lane wobble, height, bumping."""
        speed = rng.uniform(cfg.speed_min, cfg.speed_max)
        return Trajectory(
            speed=speed,
            speed_amp=0.12 * speed,
            speed_w=rng.uniform(0.1, 0.3),
            speed_phase=rng.uniform(0, 2 * np.pi),
            lane_y=lane_y,
            wobble_amp=rng.uniform(0.05, 0.2),
            wobble_w=rng.uniform(0.1, 0.3),
            wobble_phase=rng.uniform(0, 2 * np.pi),
            height=rng.uniform(cfg.cam_height_min, cfg.cam_height_max),
            pitch_std=np.deg2rad(cfg.pitch_jitter_deg),
            roll_std=np.deg2rad(cfg.roll_jitter_deg),
            bump_w=rng.uniform(2.0, 12.0, size=(2, 3)),
            bump_phase=rng.uniform(0, 2 * np.pi, size=(2, 3)),
        )

    def x_at(self, t: float) -> float:
        """Distance along the road at time t (s): v t plus a speed wave."""
        return self.speed * t + self.speed_amp / self.speed_w * (
            np.sin(self.speed_w * t + self.speed_phase) - np.sin(self.speed_phase)
        )

    def rig_pose(self, t: float) -> tuple[np.ndarray, np.ndarray, dict[str, float]]:
        """(R_world_rig, left camera centre in world, angles) at time t."""
        x = self.x_at(t)
        y = self.lane_y + self.wobble_amp * np.sin(self.wobble_w * t + self.wobble_phase)
        vx = self.speed + self.speed_amp * np.cos(self.speed_w * t + self.speed_phase)
        vy = self.wobble_amp * self.wobble_w * np.cos(self.wobble_w * t + self.wobble_phase)
        yaw = float(np.arctan2(vy, vx))
        # sum of three sinusoids with unit std (each sin has variance 1/2)
        bump = np.sin(self.bump_w * t + self.bump_phase).sum(axis=1) * np.sqrt(2.0 / 3.0)
        pitch = float(self.pitch_std * bump[0])
        roll = float(self.roll_std * bump[1])
        r = rot_z(yaw) @ rot_y(pitch) @ rot_x(roll)
        centre = np.array([x, y, self.height])
        return r, centre, {"x": float(x), "y": float(y), "yaw": yaw, "pitch": pitch, "roll": roll}


def cam_rotation(r_world_rig: np.ndarray) -> np.ndarray:
    """R_world_cam: camera axes expressed in the world (R_world_rig . R_velo_to_cam^T)."""
    return r_world_rig @ R_VELO_TO_CAM.T
