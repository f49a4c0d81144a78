"""Simulated 64-beam spinning lidar (HDL-64E-like elevations), written as KITTI velodyne points.

The scan is a grid of 64 beams x N azimuth columns, cast with the same exact (compiled) ray
caster as the cameras. The 360 degrees are split into four 90-degree sectors, each treated as a virtual
pinhole for the box culling (conservative in azimuth and elevation, hence still exact).
"""

from __future__ import annotations

import numpy as np

from . import scene as S
from .raycast import cast, project_bounds

#: beam elevations (degrees), ascending: 32 lower beams at 1/2 deg, 32 upper beams at 1/3 deg
ELEVATIONS_DEG = np.concatenate([np.linspace(-24.33, -8.83, 32), np.linspace(-8.33, 2.0, 32)])
# lidar reflectance by class id (KITTI's 4th channel is in [0, 1])
_REFLECT = np.array([0.0, 0.22, 0.75, 0.3, 0.35, 0.15, 0.3, 0.3, 0.2, 0.18, 0.45, 0.5, 0.5], np.float32)


class LidarGrid:
    """Beam directions in the rig frame and the sector layout of the azimuth columns."""

    def __init__(self, step_deg: float):
        n = int(4 * max(1, round(360.0 / step_deg / 4)))
        self.n_az = n
        self.step = 2 * np.pi / n
        self.az = -0.75 * np.pi + (np.arange(n) + 0.5) * self.step  # 4 contiguous sectors
        self.elev = np.deg2rad(ELEVATIONS_DEG)
        ce, se = np.cos(self.elev)[:, None], np.sin(self.elev)[:, None]
        self.dirs = np.stack(
            [ce * np.cos(self.az)[None], ce * np.sin(self.az)[None], np.broadcast_to(se, (64, n))], axis=-1
        ).astype(np.float32)
        self.comps = tuple(np.ascontiguousarray(self.dirs[..., c]) for c in range(3))  # x, y, z planes
        self.sector_az = -0.5 * np.pi + 0.5 * np.pi * np.arange(4)

    def rects(self, lo: np.ndarray, hi: np.ndarray, r_world_rig: np.ndarray, max_range: float):
        """Grid rectangles (r0, r1, c0, c1), box indices and the boxes' distances (a lower
        bound of the range of any hit: the beams are unit vectors) for boxes relative to the lidar."""
        nearest = np.clip(0.0, lo, hi)
        dist = np.linalg.norm(nearest, axis=1)
        ids = np.nonzero(dist < max_range)[0]
        q = self.n_az // 4
        a = self.sector_az[:, None]  # the four sectors at once: (4, N) arrays
        ca, sa = np.cos(self.sector_az), np.sin(self.sector_az)
        zero, one = np.zeros(4), np.ones(4)
        # sector x right, y down, z forward
        axes = np.stack([np.stack([sa, -ca, zero], 1), np.stack([zero, zero, -one], 1), np.stack([ca, sa, zero], 1)], 1)
        u0, u1, v0, v1, ok = project_bounds(lo[ids], hi[ids], axes @ r_world_rig.T)
        with np.errstate(invalid="ignore"):
            d0 = np.clip(-np.arctan(u1), -np.pi / 4, np.pi / 4)
            d1 = np.clip(-np.arctan(u0), -np.pi / 4, np.pi / 4)
            cmin = np.cos(np.maximum(np.abs(d0), np.abs(d1)))
            tan_lo = np.minimum(-v1, -v1 * cmin)
            tan_hi = np.maximum(-v0, -v0 * cmin)
            e_lo, e_hi = np.arctan(tan_lo), np.arctan(tan_hi)
            c0 = np.floor((a + d0 + 0.75 * np.pi) / self.step - 0.5) - 1
            c1 = np.ceil((a + d1 + 0.75 * np.pi) / self.step - 0.5) + 2
        first = (np.arange(4) * q)[:, None]
        c0 = np.clip(np.nan_to_num(c0), first, first + q)
        c1 = np.clip(np.nan_to_num(c1), first, first + q)
        r0 = np.clip(np.searchsorted(self.elev, e_lo) - 1, 0, 64)
        r1 = np.clip(np.searchsorted(self.elev, e_hi) + 1, 0, 64)
        keep = ok & (c1 > c0) & (r1 > r0)  # (4, N): sector by sector, boxes in id order
        rects = np.stack([r0, r1, c0, c1], axis=-1)[keep].astype(np.int64)
        box = np.broadcast_to(ids, keep.shape)[keep]
        return rects, box, dist[box].astype(np.float32)


def scan(
    grid: LidarGrid,
    scene: S.Scene,
    native_scene,
    lo: np.ndarray,
    hi: np.ndarray,
    origin: np.ndarray,
    r_world_rig: np.ndarray,
    max_range: float,
    noise: float,
    rng: np.random.Generator,
) -> np.ndarray:
    """(N, 4) float32 velodyne points (x fwd, y left, z up, reflectance) of one sweep.

    The lidar frame is the rig frame at `origin`; lo/hi are the world boxes at this time and
    native_scene = shading.native_scene(scene)."""
    r32 = r_world_rig.astype(np.float32)
    dx, dy, dz = grid.comps
    rays = np.empty(dx.shape + (4,), np.float32)  # world directions; unit length
    for c in range(3):
        rays[..., c] = dx * r32[c, 0] + dy * r32[c, 1] + dz * r32[c, 2]
    rays[..., 3] = 1.0
    rects, ids, bound = grid.rects(lo - origin, hi - origin, r_world_rig, max_range)
    hits = cast(native_scene, rays, origin, lo, hi, rects, ids, bound)
    keep = np.flatnonzero(hits.t < max_range)  # (inf: no hit)
    t = hits.t.ravel().take(keep)
    if noise > 0:
        t = t + rng.normal(0.0, noise, t.shape).astype(np.float32)
    pts = np.empty((t.size, 4), np.float32)
    for c in range(3):
        np.multiply(t, grid.comps[c].ravel().take(keep), out=pts[:, c])
    refl = _REFLECT.take(hits.cls.ravel().take(keep)) + rng.uniform(-0.05, 0.05, t.shape).astype(np.float32)
    pts[:, 3] = np.clip(refl, 0.0, 1.0)
    return pts
