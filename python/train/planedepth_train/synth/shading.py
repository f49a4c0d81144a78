"""Materials and lighting: turns ray hits into a linear RGB image.

Every pattern (asphalt grain, lane markings, paving joints, bricks, windows, wheels) is a
function of the 3-D surface point, filtered to the pixel footprint, so both cameras and all
frames see the same surface texture; lighting is Lambert with a per-drive sun, an ambient
term and a slow per-frame gain drift (no cast shadows).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from . import scene as S
from .raycast import Dirs, Hits, hit_normals
from .texture import coarse_noise, multi_noise, noise, pulse, stripes


def rows(a: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """a[idx] for a C-contiguous (n, 3) float32 array, as one 12-byte gather (much faster)."""
    return np.ascontiguousarray(a).view("V12").ravel()[idx].view(np.float32).reshape(-1, 3)


#: (n, 3) albedo and an optional (n,) lane-marking mask
Albedo = tuple[np.ndarray, "np.ndarray | None"]


@dataclass
class Surf:
    """A contiguous run of hits of one material: world point, footprint (m), normal, box id."""

    p: np.ndarray  # (3, n) float32 world point
    fp: np.ndarray  # (n,)
    n: np.ndarray  # (3, n) unit normal
    obj: np.ndarray  # (n,) int32 (-1 = ground)


Material = Callable[[Surf, S.Scene, np.ndarray, np.ndarray], Albedo]


def _road(s: Surf, sc: S.Scene, lo: np.ndarray, hi: np.ndarray) -> Albedo:
    """Asphalt grain and patches with dashed centre line and optional solid lane lines."""
    x, y, fp, road = s.p[0], s.p[1], s.fp, sc.road
    n = multi_noise(x, y, fp, 0.008)
    g = 0.27 + 0.06 * n + 0.02 * coarse_noise(x * 0.11, y * 0.11, 0.05)
    mark = np.zeros(x.size, np.float32)
    if road.centre_line:
        mark = pulse(y, 0.12, fp) * stripes(x - 0.5 * road.dash, road.dash + road.gap, road.dash, fp)
    if road.edge_lines:
        for yc in (road.lane_width, -road.lane_width):
            mark = np.maximum(mark, pulse(y - yc, 0.12, fp))
    g = g + (0.78 + 0.1 * np.clip(n, -1, 1) - g) * mark
    return g[:, None] * np.array([1.0, 1.0, 1.02], np.float32), mark > 0.5


def _sidewalk(s: Surf, sc: S.Scene, lo: np.ndarray, hi: np.ndarray) -> Albedo:
    """Paving slabs (0.3 m) with dark joints."""
    x, y, fp = s.p[0], s.p[1], s.fp
    n = multi_noise(x + 300.0, y, fp, 0.01)
    joints = np.maximum(stripes(x, 0.3, 0.012, fp), stripes(y - sc.road.half_width, 0.3, 0.012, fp))
    g = (0.5 + 0.07 * n) * (1.0 - 0.45 * joints)
    return g[:, None] * np.array([1.0, 0.96, 0.92], np.float32), None


def _kerb(s: Surf, sc: S.Scene, lo: np.ndarray, hi: np.ndarray) -> Albedo:
    """Granite kerb stones."""
    n = noise(s.p[0] * 1.3, s.p[2] * 1.3 + 50.0, s.fp, 0.008)
    return np.repeat((0.58 + 0.08 * n)[:, None], 3, axis=1), None


def _terrain(s: Surf, sc: S.Scene, lo: np.ndarray, hi: np.ndarray) -> Albedo:
    """Grass behind the sidewalk."""
    n = multi_noise(s.p[0], s.p[1] + 777.0, s.fp, 0.012)
    return np.array([0.22, 0.3, 0.12], np.float32) * (1.0 + 0.35 * n)[:, None], None


def _face_coords(s: Surf, sc: S.Scene) -> tuple[np.ndarray, np.ndarray]:
    """Surface coordinates (a, b) of box faces (horizontal, vertical), with per-box offsets."""
    a = np.where(np.abs(s.n[0]) > 0.5, s.p[1], s.p[0]) + sc.tex_off[:, 0].take(s.obj)
    b = np.where(np.abs(s.n[2]) < 0.5, s.p[2], s.p[1]) + sc.tex_off[:, 1].take(s.obj)
    return a, b


def _facade(s: Surf, sc: S.Scene, lo: np.ndarray, hi: np.ndarray) -> Albedo:
    """Plaster or brick walls with a centred window grid on vertical faces."""
    o, p, fp = s.obj, s.p, s.fp
    a, b = _face_coords(s, sc)
    z = p[2]
    alb = rows(sc.color, o) * (1.0 + 0.08 * multi_noise(a, b, fp, 0.012))[:, None]
    if sc.style[o[0]] == S.BRICK:
        row = np.floor(z / 0.075)
        ab = a + 0.12 * (row % 2)
        mortar = np.maximum(stripes(z, 0.075, 0.012, fp), stripes(ab, 0.24, 0.012, fp))
        idx = (np.floor(ab / 0.24).astype(np.int64) * 73856093) ^ (row.astype(np.int64) * 19349663)
        jit = (((idx ^ (idx >> 13)) * 1274126177) & 0xFFFF).astype(np.float32) / 65535.0 - 0.5
        fade = np.clip(1.0 - fp / 0.05, 0.0, 1.0)
        alb = alb * ((1.0 + 0.25 * jit * fade) * (1 - mortar))[:, None] + (mortar * 0.72)[:, None]
    has = (sc.windows[:, 0].take(o) > 0) & (np.abs(s.n[2]) < 0.5)
    if has.any():
        _windows(alb, has, a, p, fp, o, s.n, sc.windows, lo, hi)
    return alb, None


def _windows(alb: np.ndarray, has: np.ndarray, a: np.ndarray, p: np.ndarray, fp: np.ndarray, o: np.ndarray,
             n: np.ndarray, win: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> None:
    """Paint a centred grid of framed dark windows onto facade pixels `has` (in place);
    win is the per-box window table (spacing, storey height, width, height, sill)."""
    oh = o[has]
    along_x = np.abs(n[0][has]) < 0.5
    lo0, lo1 = lo[:, 0][oh], lo[:, 1][oh]
    span = np.where(along_x, hi[:, 0][oh] - lo0, hi[:, 1][oh] - lo1)
    a_loc = np.where(along_x, p[0][has] - lo0, p[1][has] - lo1)
    sx, fh, ww, wh, sill = (np.ascontiguousarray(win[:, i]).take(oh) for i in range(5))
    a_loc -= 0.5 * np.mod(span, sx) + 0.5 * sx  # centre the grid on the face
    zh, f = p[2][has], fp[has]
    zc = np.mod(zh, fh) - (sill + 0.5 * wh)
    ac = np.mod(a_loc + 0.5 * sx, sx) - 0.5 * sx
    # only pixels near a window (frame + footprint margin) on a storey below the roof need them
    storey = np.floor(zh / fh)
    near = ((np.abs(ac) < 0.5 * ww + 0.1 + f) & (np.abs(zc) < 0.5 * wh + 0.1 + f)
            & ((storey + 1) * fh <= hi[:, 2][oh] + 0.01))
    idx = np.flatnonzero(has)[near]
    ac, zc, f, ww, wh, zh, fh = ac[near], zc[near], f[near], ww[near], wh[near], zh[near], fh[near]
    cov = pulse(ac, ww, f) * pulse(zc, wh, f)
    frame = pulse(ac, ww + 0.16, f) * pulse(zc, wh + 0.16, f) - cov
    glass = 0.1 + 0.05 * coarse_noise(a[idx], zh, 0.1) + 0.05 * np.mod(zh, fh) / fh
    sub = rows(alb, idx) * (1 - cov - frame)[:, None]
    sub += (cov * glass)[:, None] * np.array([0.8, 0.9, 1.0], np.float32) + frame[:, None] * 0.85
    alb[idx] = sub


def _noisy(contrast: float, texel: float, sa: float = 1.0, sb: float = 1.0, multi: bool = False) -> Material:
    """Base colour modulated by (multi-)noise of the face coordinates."""

    def f(s: Surf, sc: S.Scene, lo: np.ndarray, hi: np.ndarray) -> Albedo:
        a, b = _face_coords(s, sc)
        fn = multi_noise if multi else noise
        n = fn(a * sa, b * sb, s.fp * max(sa, sb), texel)
        return rows(sc.color, s.obj) * np.clip(1.0 + contrast * n, 0.15, 3.0)[:, None], None

    return f


def _paint(s: Surf, sc: S.Scene, lo: np.ndarray, hi: np.ndarray) -> Albedo:
    """Car body: low-texture paint, dark bumper band, wheels on the side faces."""
    a, b = _face_coords(s, sc)
    o, p, fp = s.obj, s.p, np.maximum(s.fp, 1e-3)
    base = rows(sc.color, o) * (1.0 + 0.05 * noise(a, b, fp, 0.01))[:, None]
    x0, x1 = lo[o, 0], hi[o, 0]
    length = x1 - x0
    wheel = np.zeros(o.size, np.float32)
    for xc in (x0 + 0.18 * length, x1 - 0.18 * length):
        r = np.hypot(p[0] - xc, p[2] - 0.33)
        wheel = np.maximum(wheel, np.clip((0.33 - r) / fp + 0.5, 0, 1))
    wheel *= np.abs(s.n[1]) > 0.5
    dark = np.maximum(wheel, 0.6 * np.clip((0.4 - p[2]) / fp + 0.5, 0, 1))
    return base * (1 - dark)[:, None] + (0.06 * dark)[:, None], None


_GROUND = {S.ROAD: _road, S.SIDEWALK: _sidewalk, S.KERB: _kerb, S.TERRAIN: _terrain}
_BOX = {
    S.PLASTER: _facade, S.BRICK: _facade, S.CONCRETE: _noisy(0.12, 0.01, multi=True),
    S.LEAVES: _noisy(0.55, 0.01, 1.7, 1.7, multi=True), S.BARK: _noisy(0.3, 0.01, 3.0, 0.6),
    S.METAL: _noisy(0.06, 0.01), S.PAINT: _paint, S.GLASS: _noisy(0.12, 0.02, 0.3, 1.0),
}


def sky(dx: np.ndarray, dy: np.ndarray, dz: np.ndarray, off: np.ndarray) -> np.ndarray:
    """Sky colour by direction: horizon haze to zenith blue, soft clouds (per-drive offset)."""
    e = np.clip(dz / np.sqrt(dx * dx + dy * dy + dz * dz), 0.0, 1.0)
    az = np.arctan2(dy, dx)
    k = (np.clip(e / 0.45, 0, 1) ** 0.7)[:, None]
    col = np.array([0.86, 0.9, 0.95], np.float32) * (1 - k) + np.array([0.45, 0.62, 0.9], np.float32) * k
    cl = np.clip(coarse_noise(az * 40.0 + off[0], e * 80.0 + off[1], 1.0) * 0.5, 0, 1)[:, None]
    return col * (1 - cl) + cl * 0.97


def shade(hits: Hits, d: Dirs, origin: np.ndarray, pixel_angle: float, sc: S.Scene,
          lo: np.ndarray, hi: np.ndarray, gain: float) -> tuple[np.ndarray, np.ndarray]:
    """Linear RGB (R, C, 3) float32 and refined class ids (lane markings) of a hit grid.

    lo/hi are the world boxes at this time; d the ray grid from world point `origin`."""
    shape = hits.t.shape
    t = hits.t.ravel()
    dx, dy, dz = (c.ravel() for c in d)
    fin = np.isfinite(t)
    rgb = np.empty((t.size, 3), np.float32)
    rv = rgb.view("V12").ravel()
    out_cls = hits.cls.ravel().copy()
    sk = np.flatnonzero(~fin)
    rv[sk] = sky(dx[sk], dy[sk], dz[sk], sc.light["sky_off"]).view("V12").ravel()
    idx = np.flatnonzero(fin)
    cls = out_cls[idx]
    obj = hits.obj.ravel()[idx]
    key = np.where(obj >= 0, 16 + sc.style[np.maximum(obj, 0)], cls).astype(np.uint8)
    order = np.argsort(key, kind="stable")  # radix sort for uint8 keys
    idx, key, cls, obj = idx[order], key[order], cls[order], obj[order]
    th = t[idx]
    hd = (dx[idx], dy[idx], dz[idx])
    q = [th * c for c in hd]  # hit point relative to the origin
    o32 = origin.astype(np.float32)
    nt = hit_normals(cls, obj, hits.axis.ravel()[idx], hd)
    dl = np.sqrt(hd[0] * hd[0] + hd[1] * hd[1] + hd[2] * hd[2])
    cos = np.abs(nt[0] * hd[0] + nt[1] * hd[1] + nt[2] * hd[2]) / dl
    fp = (th * dl * np.float32(pixel_angle)) / np.sqrt(np.maximum(cos, np.float32(0.03)))
    p = np.stack([q[0] + o32[0], q[1] + o32[1], q[2] + o32[2]])
    alb = np.empty((idx.size, 3), np.float32)
    lane = np.zeros(idx.size, bool)
    groups = np.unique(key)
    starts = np.searchsorted(key, groups)
    ends = np.searchsorted(key, groups, side="right")
    for g, a, b in zip(groups, starts, ends):
        fn = _GROUND.get(int(g)) if g < 16 else _BOX[int(g) - 16]
        if fn is None:
            alb[a:b] = 0.5
            continue
        col, mark = fn(Surf(p=p[:, a:b], fp=fp[a:b], n=nt[:, a:b], obj=obj[a:b]), sc, lo, hi)
        alb[a:b] = col
        if mark is not None:
            lane[a:b] = mark
    light = sc.light
    sun = light["sun"]
    lam = np.maximum(nt[0] * sun[0] + nt[1] * sun[1] + nt[2] * sun[2], np.float32(0.0))
    amb = light["ambient"]
    occl = np.where(np.abs(nt[2]) < 0.5, 1.0 - 0.3 * np.exp(-p[2] / np.float32(0.5)), np.float32(1.0))
    alb *= ((amb + (1.0 - amb) * np.float32(1.1) * lam) * occl)[:, None]
    rv[idx] = alb.view("V12").ravel()
    out_cls[idx[lane]] = S.LANE
    rgb *= light["tint"] * np.float32(gain)
    return rgb.reshape(shape + (3,)), out_cls.reshape(shape)
