"""Exact ray casting: analytic ray-plane (ground, kerbs) and ray-box (slab) hits.

The per-ray work is compiled (crates/planedepth-synth, module ``planedepth_synth``, built
and installed into .venv by scripts/setup.sh): rays come as a grid of (dx, dy, dz, length)
float32 records in world axes from one origin, and boxes are only slab-tested on the grid
rectangle their near-plane-clipped projection covers (project_bounds, here), which is exact
for pinhole grids (a box is convex, lines project to lines), nearest box first. Cameras and
the lidar use this one caster.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

_CORNERS = np.array([[(i >> k) & 1 for k in range(3)] for i in range(8)], np.float64)
_EDGES = np.array([(i, i | (1 << k)) for i in range(8) for k in range(3) if not i & (1 << k)])

#: face codes: 0..5 box faces lo_x, hi_x, lo_y, hi_y, lo_z, hi_z (outward normal -x, +x, -y,
#: +y, -z, +z; shading gives kerb faces 2 and 3), 6 horizontal ground (and no box hit)
FACE_CODES = 7


@lru_cache(maxsize=1)
def native():
    """The compiled core (``planedepth_synth``); a clear error if it is not installed."""
    try:
        import planedepth_synth
    except ImportError as e:  # pragma: no cover - depends on the installation
        raise ImportError(
            "the synthetic world needs its compiled core `planedepth_synth` "
            "(crates/planedepth-synth), which is not installed in this Python: "
            f"run `bash scripts/setup.sh` ({e})"
        ) from e
    return planedepth_synth


@dataclass
class Hits:
    """Per-ray nearest hit: ray parameter t (inf = nothing), class id, box index (-1 = ground
    or nothing) and the face code of the entry (FACE_CODES)."""

    t: np.ndarray  # (R, C) float32
    cls: np.ndarray  # (R, C) uint8
    obj: np.ndarray  # (R, C) int32
    code: np.ndarray  # (R, C) uint8


def project_bounds(lo: np.ndarray, hi: np.ndarray, r_sensor: np.ndarray, near: float = 0.05):
    """Normalised image bounds (u0, u1, v0, v1, ok) of boxes (corners relative to the sensor)
    seen by a pinhole whose axes (x right, y down, z forward) are the rows of r_sensor; with a
    stack of k sensors r_sensor (k, 3, 3) every output is (k, N)."""
    corners = lo[:, None, :] + _CORNERS[None] * (hi - lo)[:, None, :]
    c = corners @ np.swapaxes(r_sensor, -1, -2)[..., None, :, :] if r_sensor.ndim == 3 else corners @ r_sensor.T
    a, b = c[..., _EDGES[:, 0], :], c[..., _EDGES[:, 1], :]
    za, zb = a[..., 2], b[..., 2]
    cross = (za - near) * (zb - near) < 0
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(cross, (near - za) / (zb - za), 0.0)
    pts = np.concatenate([c, a + s[..., None] * (b - a)], axis=-2)
    valid = np.concatenate([c[..., 2] >= near, cross], axis=-1)
    z = np.where(valid, np.maximum(pts[..., 2], near), 1.0)
    u, v = pts[..., 0] / z, pts[..., 1] / z
    u0 = np.where(valid, u, np.inf).min(-1)
    u1 = np.where(valid, u, -np.inf).max(-1)
    v0 = np.where(valid, v, np.inf).min(-1)
    v1 = np.where(valid, v, -np.inf).max(-1)
    return u0, u1, v0, v1, valid.any(-1)


def cast(
    scene,
    rays: np.ndarray,
    origin: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    rects: np.ndarray,
    ids: np.ndarray,
    bound: np.ndarray | None = None,
) -> Hits:
    """Nearest hit for every ray of the grid rays ((R, C, 4) float32: world direction, length)
    from world point origin, by the compiled caster.

    scene is the drive's compiled scene (shading.native_scene); lo/hi all boxes in world
    coordinates at this time; rects/ids the grid rectangles of the boxes worth testing and
    bound an optional lower bound of the ray parameter of each one's hits (boxes are tested
    nearest bound first; a box replaces a hit only if strictly nearer)."""
    t, cls, obj, code = native().cast(
        scene, rays, np.asarray(origin, np.float64), *_boxes(lo, hi), *_cull(rects, ids, bound)
    )
    return Hits(t=t, cls=cls, obj=obj, code=code)


def _boxes(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return np.ascontiguousarray(lo, np.float64), np.ascontiguousarray(hi, np.float64)


def _cull(rects: np.ndarray, ids: np.ndarray, bound: np.ndarray | None):
    """The culling arrays in the dtypes of the compiled caster."""
    rects = np.ascontiguousarray(np.asarray(rects, np.int64).reshape(-1, 4))
    ids = np.ascontiguousarray(ids, np.int64)
    return rects, ids, None if bound is None else np.ascontiguousarray(bound, np.float32)
