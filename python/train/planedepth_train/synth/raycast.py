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
#: boxes whose pixel rectangle is smaller than this are slab-tested in one batch (_cast_small)
SMALL_AREA = 2048


@dataclass
class Hits:
    """Per-ray nearest hit: ray parameter t (inf = nothing), class id, box index (-1 = ground)
    and (faces=True) the face code of the box face hit (garbage on ground and sky rays)."""

    t: np.ndarray  # (R, C) float32
    cls: np.ndarray  # (R, C) uint8
    obj: np.ndarray  # (R, C) intp
    code: np.ndarray | None = None  # (R, C) int8, see FACE_CODES


#: face codes: 0..5 box faces lo_x, hi_x, lo_y, hi_y, lo_z, hi_z (outward normal -x, +x, -y,
#: +y, -z, +z; shading gives kerb faces 2 and 3), 6 horizontal ground
FACE_CODES = 7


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


def safe_inverse(d: np.ndarray) -> np.ndarray:
    """1/d with exact zeros (|d| < 1e-12) nudged so the slab test never sees 0 * inf."""
    d = np.asarray(d, np.float32)
    if np.abs(d).min(initial=np.inf) < 1e-12:  # rare: only then the copy with the nudge
        d = np.where(np.abs(d) < 1e-12, np.float32(1e-12), d).astype(np.float32, copy=False)
        return np.divide(np.float32(1.0), d, out=d)
    return np.divide(np.float32(1.0), d)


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
               t: np.ndarray, obj: np.ndarray, bound: np.ndarray | None = None) -> None:
    """Slab test of box k on rectangle rects[k] = (r0, r1, c0, c1); updates t and obj in place
    (box ids[k] replaces a hit only if strictly nearer, so ties go to the earlier box).

    Exact and cheaper than the textbook test: for a slab the origin lies outside of, the entry
    and exit planes are known from the side it lies on (a ray going the other way gets
    entry > exit and misses), and a slab the origin lies inside only bounds the exit. With
    `bound` (a lower bound of the ray parameter of any hit on box k) boxes are tested nearest
    first and skipped when every ray of their rectangle already hit something nearer. Boxes
    with rectangles under SMALL_AREA pixels are tested all at once afterwards (_cast_small,
    same result). The entry face is found afterwards, per hit (entry_faces)."""
    lo32, hi32 = lo.astype(np.float32), hi.astype(np.float32)
    rects = np.asarray(rects, np.int64).reshape(-1, 4)
    order = np.arange(len(ids)) if bound is None else np.argsort(bound, kind="stable")
    out_all = (lo32 > 0) | (hi32 < 0)
    visible = out_all.any(1)  # the origin inside a box: it sees nothing of it
    small = (rects[:, 1] - rects[:, 0]) * (rects[:, 3] - rects[:, 2]) < SMALL_AREA
    outside = out_all.tolist()
    lol, hil, rl, idl = lo32.tolist(), hi32.tolist(), rects.tolist(), np.asarray(ids).tolist()
    bl = None if bound is None else np.asarray(bound, np.float32).tolist()
    for k in order[visible[order] & ~small[order]].tolist():
        out, lk, hk = outside[k], lol[k], hil[k]
        r0, r1, c0, c1 = rl[k]
        sl = (slice(r0, r1), slice(c0, c1))
        ts = t[sl]
        if bl is not None and ts.max() < bl[k]:
            continue
        tn = tf = None
        for a in range(3):
            ia = inv[a][sl]
            if out[a]:
                near, far = (lk[a], hk[a]) if lk[a] > 0 else (hk[a], lk[a])
                te = ia * near
                tx = ia * far
                tn = te if tn is None else np.maximum(tn, te, out=tn)
            else:  # only slabs the origin is outside of can be the entry face
                tx = ia * lk[a]
                np.maximum(tx, ia * hk[a], out=tx)
            tf = tx if tf is None else np.minimum(tf, tx, out=tf)
        hit = tn <= tf
        hit &= tn < ts
        np.copyto(ts, tn, where=hit)
        np.copyto(obj[sl], idl[k], where=hit)
    rank = np.empty(len(ids), np.int64)
    rank[order] = np.arange(len(ids))
    _cast_small(inv, lo32, hi32, rects, np.asarray(ids), rank, np.flatnonzero(visible & small), t, obj)


def _cast_small(inv: Dirs, lo32: np.ndarray, hi32: np.ndarray, rects: np.ndarray, ids: np.ndarray,
                rank: np.ndarray, sel: np.ndarray, t: np.ndarray, obj: np.ndarray) -> None:
    """The slab test of the boxes `sel` (small rectangles) on all their pixels at once, with
    the result of testing them one by one in `rank` order after everything already in t/obj.

    Per (pixel, box) pair the textbook slab test (entry = max of the slab minima, exit = min
    of the maxima, hit if 0 < entry <= exit) gives bit for bit the entry of the specialised
    test for every hit (a slab the ray runs away from has a negative exit). The nearest hit
    per pixel, ties to the lowest rank and to what t/obj held before (rank 0), is the minimum
    of the key (float32 bits of t) << 16 | rank + 1: positive floats order like their bits."""
    if not sel.size:
        return
    cols = t.shape[1]
    r0, r1, c0, c1 = rects[sel].T
    w = c1 - c0
    cnt = (r1 - r0) * w
    box = np.repeat(sel, cnt)
    local = np.arange(box.size) - np.repeat(np.cumsum(cnt) - cnt, cnt)
    wb = np.repeat(w, cnt)
    row = local // wb
    local -= row * wb  # column within the rectangle
    row += np.repeat(r0, cnt)
    local += np.repeat(c0, cnt)
    pix = row * cols + local
    planes = np.zeros((len(lo32), 8), np.float32)  # 32-byte rows: numpy's fast gather
    planes[:, :3], planes[:, 3:6] = lo32, hi32
    planes = planes.view("V32").ravel().take(box).view(np.float32).reshape(-1, 8)
    tn = tf = None
    for a in range(3):
        ia = inv[a].ravel().take(pix)
        e1 = ia * planes[:, a]
        e2 = np.multiply(ia, planes[:, 3 + a], out=ia)
        te = np.minimum(e1, e2)
        tx = np.maximum(e1, e2, out=e1)
        tn = te if tn is None else np.maximum(tn, te, out=tn)
        tf = tx if tf is None else np.minimum(tf, tx, out=tf)
    hit = tn <= tf
    hit &= tn > 0
    pix, box, tn = pix[hit], box[hit], tn[hit]
    if not pix.size:
        return
    tv, ov = t.reshape(-1), obj.reshape(-1)
    cur_obj = ov.take(pix)
    rank_of_id = np.zeros(max(int(ids.max()), int(cur_obj.max())) + 2, np.int64)  # [-1]: none / ground
    rank_of_id[ids] = rank + 1
    cur_rank = rank_of_id.take(cur_obj)
    best = np.empty(tv.size, np.int64)
    best[pix] = (tv.take(pix).view(np.int32).astype(np.int64) << 16) | cur_rank
    np.minimum.at(best, pix, (tn.view(np.int32).astype(np.int64) << 16) | (rank.take(box) + 1))
    won = best.take(pix)
    tv[pix] = (won >> 16).astype(np.int32).view(np.float32)
    win_rank = won & 0xFFFF
    by_rank = np.empty(len(ids) + 1, ov.dtype)
    by_rank[0] = 0
    by_rank[rank + 1] = ids
    np.copyto(cur_obj, by_rank.take(win_rank), where=win_rank > 0)
    ov[pix] = cur_obj  # duplicates of a pixel all write its winner


def _face_table(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(N + 1, 4) float32 per box: the entry plane of each slab (lo if the origin is below it,
    hi if above, 0 if inside: never the entry of a hit, whose entry parameter is > 0) and, as
    uint32 bits, the face code an entry through each slab gives (axis a in bits 4a..4a+3); the
    extra last row (zeros) serves obj = -1."""
    lo32, hi32 = lo.astype(np.float32), hi.astype(np.float32)
    tab = np.zeros((len(lo) + 1, 4), np.float32)
    tab[:-1, :3] = np.where(lo32 > 0, lo32, np.where(hi32 < 0, hi32, np.float32(0.0)))
    codes = 2 * np.arange(3, dtype=np.uint32) + (tab[:-1, :3] < 0)  # the hi face when above it
    tab[:-1, 3] = (codes << (4 * np.arange(3, dtype=np.uint32))).sum(1, dtype=np.uint32).view(np.float32)
    return tab


def entry_faces(inv: Dirs, lo: np.ndarray, hi: np.ndarray, obj: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Slab axis (int8 0/1/2) through which each ray entered its box obj (lo/hi relative to the
    origin; garbage where obj = -1) and the face code of that entry (FACE_CODES 0..5).

    The entry parameter of a hit is the largest of its outside slabs' entry planes (the first
    axis on ties), computed with the very products of cast_boxes, so it is that test's entry."""
    rowv = _face_table(lo, hi).view("V16").ravel().take(obj).view(np.float32).reshape(-1, 4)
    shape = inv[0].shape
    te0 = np.multiply(inv[0], rowv[:, 0].reshape(shape))
    te1 = np.multiply(inv[1], rowv[:, 1].reshape(shape))
    c1 = te1 > te0
    np.maximum(te0, te1, out=te0)
    np.multiply(inv[2], rowv[:, 2].reshape(shape), out=te1)
    c2 = te1 > te0
    ax = c1.view(np.uint8)
    np.copyto(ax, np.uint8(2), where=c2)
    sh = np.left_shift(ax, np.uint8(2), dtype=np.uint32)
    code = np.right_shift(rowv[:, 3].view(np.uint32).reshape(shape), sh, out=sh)
    code &= np.uint32(15)
    return ax.view(np.int8), code.astype(np.int8)


def entry_axes(inv: Dirs, lo: np.ndarray, hi: np.ndarray, obj: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """entry_faces as (axis, whether the entry is through the box's hi face)."""
    ax, code = entry_faces(inv, lo, hi, obj)
    return ax, (code & 1).astype(bool)


def cast(d: Dirs, o: np.ndarray, road: Road, lo: np.ndarray, hi: np.ndarray, box_cls: np.ndarray,
         rects: np.ndarray, ids: np.ndarray, bound: np.ndarray | None = None, faces: bool = True,
         inv: Dirs | None = None) -> Hits:
    """Nearest hit for every ray of the grid d from world origin o.

    lo/hi are all boxes relative to o; rects/ids the rectangles of the boxes worth testing,
    bound an optional lower bound of the ray parameter of each one's hits (see cast_boxes);
    faces=False leaves Hits.code unset (the lidar needs no normals); inv is the safe inverse of
    d (computed when not given)."""
    t, cls = cast_ground(d, o, road)
    obj = np.full(t.shape, -1, np.intp)  # intp: it indexes per-box tables (take) without conversion
    if inv is None:
        inv = tuple(safe_inverse(c) for c in d)
    cast_boxes(inv, lo[ids], hi[ids], rects, ids, t, obj, bound)
    np.copyto(cls, box_cls.take(obj), where=obj >= 0)
    hits = Hits(t=t, cls=cls, obj=obj)
    if faces:
        hits.code = entry_faces(inv, lo, hi, obj)[1]
    return hits
