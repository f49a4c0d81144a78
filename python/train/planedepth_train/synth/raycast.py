"""Exact vectorised ray casting: analytic ray-plane (ground, kerbs) and ray-box (slab) hits.

Rays come as a grid of world-axis direction components (dx, dy, dz), each (R, C) float32,
from one origin. Boxes are only slab-tested on the grid rectangle their near-plane-clipped
projection covers, which is exact for pinhole grids (a box is convex, lines project to lines).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .scene import KERB, ROAD, SIDEWALK, TERRAIN, Road

_CORNERS = np.array([[(i >> k) & 1 for k in range(3)] for i in range(8)], np.float64)
_EDGES = np.array([(i, i | (1 << k)) for i in range(8) for k in range(3) if not i & (1 << k)])

Dirs = tuple[np.ndarray, np.ndarray, np.ndarray]


@dataclass
class Hits:
    """Per-ray nearest hit: ray parameter t (inf = nothing), class id, box index (-1 = ground)."""

    t: np.ndarray  # (R, C) float32
    cls: np.ndarray  # (R, C) uint8
    obj: np.ndarray  # (R, C) int32
    axis: np.ndarray  # (R, C) int8 entry slab axis of box hits


def project_bounds(lo: np.ndarray, hi: np.ndarray, r_sensor: np.ndarray, near: float = 0.05):
    """Normalised image bounds (u0, u1, v0, v1, ok) of boxes (corners relative to the sensor)
    seen by a pinhole whose axes (x right, y down, z forward) are the rows of r_sensor."""
    corners = lo[:, None, :] + _CORNERS[None] * (hi - lo)[:, None, :]
    c = corners @ r_sensor.T
    a, b = c[:, _EDGES[:, 0]], c[:, _EDGES[:, 1]]
    za, zb = a[..., 2], b[..., 2]
    cross = (za - near) * (zb - near) < 0
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(cross, (near - za) / (zb - za), 0.0)
    pts = np.concatenate([c, a + s[..., None] * (b - a)], axis=1)
    valid = np.concatenate([c[..., 2] >= near, cross], axis=1)
    z = np.where(valid, np.maximum(pts[..., 2], near), 1.0)
    u, v = pts[..., 0] / z, pts[..., 1] / z
    u0 = np.where(valid, u, np.inf).min(1)
    u1 = np.where(valid, u, -np.inf).max(1)
    v0 = np.where(valid, v, np.inf).min(1)
    v1 = np.where(valid, v, -np.inf).max(1)
    return u0, u1, v0, v1, valid.any(1)


def safe_inverse(d: np.ndarray) -> np.ndarray:
    """1/d with exact zeros nudged so the slab test never sees 0 * inf."""
    d = np.where(np.abs(d) < 1e-12, np.float32(1e-12), d).astype(np.float32, copy=False)
    return np.divide(np.float32(1.0), d, out=d)


def cast_ground(d: Dirs, o: np.ndarray, road: Road) -> tuple[np.ndarray, np.ndarray]:
    """Road (Z=0, |Y|<half), raised sidewalk/terrain (Z=kerb, |Y|>=half) and kerb faces.

    Returns t (inf = no hit) and class id for every ray from world origin o. Only the band of
    grid rows holding a downward ray is computed (the origin is above the kerbs, so no other
    ray can hit the ground)."""
    dz = d[2]
    t = np.full(dz.shape, np.inf, np.float32)
    cls = np.zeros(dz.shape, np.uint8)
    down = np.flatnonzero((dz < 0).any(axis=1))
    if down.size:
        sl = slice(int(down[0]), int(down[-1]) + 1)
        t[sl], cls[sl] = _ground_rows(d[1][sl], dz[sl], o, road)
    return t, cls


def _ground_rows(dy: np.ndarray, dz: np.ndarray, o: np.ndarray, road: Road) -> tuple[np.ndarray, np.ndarray]:
    """cast_ground on a band of rows."""
    rw, hk = np.float32(road.half_width), np.float32(road.kerb_height)
    oy, oz = np.float32(o[1]), np.float32(o[2])
    inf = np.float32(np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv_dz = np.divide(np.float32(1.0), dz)
        np.copyto(inv_dz, -inf, where=dz >= 0)
        t_road = inv_dz * -oz
        y = t_road * dy
        y += oy
        np.copyto(t_road, inf, where=np.abs(y, out=y) >= rw)
        t_up = inv_dz * (hk - oz)
        y_up = t_up * dy
        y_up += oy
        np.abs(y_up, out=y_up)
        np.copyto(t_up, inf, where=y_up < rw)
        t = np.minimum(t_road, t_up)
        if abs(oy) < rw:
            face = np.where(dy > 0, rw, -rw)
            face -= oy
            t_kerb = np.divide(face, dy, out=face)
            zk = t_kerb * dz
            zk += oz
            ok = (zk >= 0) & (zk <= hk) & (t_kerb > 0)
            np.copyto(t_kerb, inf, where=~ok)
            np.minimum(t, t_kerb, out=t)
        else:
            t_kerb = None
    np.copyto(t, inf, where=t < 0)
    fin = np.isfinite(t)
    side = np.where(y_up < rw + np.float32(road.sidewalk_width), np.uint8(SIDEWALK), np.uint8(TERRAIN))
    cls = np.where(t == t_road, np.uint8(ROAD), side)
    if t_kerb is not None:
        np.copyto(cls, np.uint8(KERB), where=t == t_kerb)
    np.copyto(cls, np.uint8(0), where=~fin)
    return t, cls


def cast_boxes(inv: Dirs, lo: np.ndarray, hi: np.ndarray, rects: np.ndarray, ids: np.ndarray,
               t: np.ndarray, obj: np.ndarray, axis: np.ndarray | None, bound: np.ndarray | None = None) -> None:
    """Slab test of box k on rectangle rects[k] = (r0, r1, c0, c1); updates in place t, obj and
    axis (the slab axis 0/1/2 through which the ray entered the box, i.e. the hit face; None:
    not wanted).

    Exact and cheaper than the textbook test: for a slab the origin lies outside of, the entry
    and exit planes are known from the side it lies on (a ray going the other way gets
    entry > exit and misses), and a slab the origin lies inside only bounds the exit. With
    `bound` (a lower bound of the ray parameter of any hit on box k) boxes are tested nearest
    first and skipped when every ray of their rectangle already hit something nearer."""
    lo32, hi32 = lo.astype(np.float32), hi.astype(np.float32)
    order = range(len(ids)) if bound is None else np.argsort(bound, kind="stable").tolist()
    outside = ((lo32 > 0) | (hi32 < 0)).tolist()
    lol, hil, rl, idl = lo32.tolist(), hi32.tolist(), np.asarray(rects).tolist(), np.asarray(ids).tolist()
    bl = None if bound is None else np.asarray(bound, np.float32).tolist()
    for k in order:
        out, lk, hk = outside[k], lol[k], hil[k]
        if not (out[0] or out[1] or out[2]):  # origin inside the box: it sees nothing of it
            continue
        r0, r1, c0, c1 = rl[k]
        sl = (slice(r0, r1), slice(c0, c1))
        ts = t[sl]
        if bl is not None and ts.max() < bl[k]:
            continue
        tn = tf = None
        ax: np.ndarray | int = 0
        for a in range(3):
            ia = inv[a][sl]
            if out[a]:
                near, far = (lk[a], hk[a]) if lk[a] > 0 else (hk[a], lk[a])
                te = ia * near
                tx = ia * far
                if tn is None:
                    tn, ax = te, a
                else:
                    if axis is not None:  # entry axis: the last strictly later entry plane
                        ax = np.where(te > tn, np.int8(a), np.int8(ax) if isinstance(ax, int) else ax)
                    np.maximum(tn, te, out=tn)
            else:  # only slabs the origin is outside of can be the entry face
                tx = ia * lk[a]
                np.maximum(tx, ia * hk[a], out=tx)
            tf = tx if tf is None else np.minimum(tf, tx, out=tf)
        hit = tn <= tf
        hit &= tn < ts
        np.copyto(ts, tn, where=hit)
        np.copyto(obj[sl], idl[k], where=hit)
        if axis is not None:
            np.copyto(axis[sl], ax, where=hit)


def cast(d: Dirs, o: np.ndarray, road: Road, lo: np.ndarray, hi: np.ndarray, box_cls: np.ndarray,
         rects: np.ndarray, ids: np.ndarray, bound: np.ndarray | None = None, faces: bool = True) -> Hits:
    """Nearest hit for every ray of the grid d from world origin o.

    lo/hi are all boxes relative to o; rects/ids the rectangles of the boxes worth testing,
    bound an optional lower bound of the ray parameter of each one's hits (see cast_boxes);
    faces=False leaves Hits.axis at 0 (the lidar needs no normals)."""
    t, cls = cast_ground(d, o, road)
    obj = np.full(t.shape, -1, np.int32)
    axis = np.zeros(t.shape, np.int8)
    inv = tuple(safe_inverse(c) for c in d)
    cast_boxes(inv, lo[ids], hi[ids], rects, ids, t, obj, axis if faces else None, bound)
    np.copyto(cls, box_cls.take(obj), where=obj >= 0)
    return Hits(t=t, cls=cls, obj=obj, axis=axis)
