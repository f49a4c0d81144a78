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
from .raycast import Dirs, Hits
from .texture import coarse_noise, multi_noise, noise, pulse, stripes


def rows(a: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """(k, 4) float32 rows idx of an (n, 3) or (n, 4) float32 table as one 16-byte gather:
    numpy copies 16-byte items much faster than 12-byte ones (or rows of floats); a 3-column
    (small) table is padded first, the 4th column is unused."""
    if a.shape[1] == 3:
        a = np.concatenate([a, np.zeros((len(a), 1), np.float32)], 1)
    return np.ascontiguousarray(a, np.float32).view("V16").ravel().take(idx).view(np.float32).reshape(-1, 4)


def put_rows(dst: np.ndarray, idx: np.ndarray, src: np.ndarray) -> None:
    """dst[idx] = src for (n, 4) / (k, 4) float32 arrays, as one 16-byte scatter."""
    dst.view("V16").ravel()[idx] = np.ascontiguousarray(src, np.float32).view("V16").ravel()


def mul_cols(m: np.ndarray, f: np.ndarray) -> np.ndarray:
    """m[:, c] *= f for the 3 colour columns of an (n, 4) float32 array, in place (numpy broadcasts
    over a length-3 last axis 2-3x slower than over three long strided columns)."""
    for c in range(3):
        m[:, c] *= f
    return m


def add_cols(m: np.ndarray, f: np.ndarray) -> np.ndarray:
    """m[:, c] += f for the 3 columns, in place."""
    for c in range(3):
        m[:, c] += f
    return m


def outer3(f: np.ndarray, colour) -> np.ndarray:
    """(n, 4) float32 f[:, None] * colour[None, :] (colour: 3 numbers; column 3 unused)."""
    out = np.empty((f.size, 4), np.float32)
    for c in range(3):
        np.multiply(f, np.float32(colour[c]), out=out[:, c])
    return out


#: (n, 4) albedo (column 3 unused) and an optional (n,) lane-marking mask
Albedo = tuple[np.ndarray, "np.ndarray | None"]


@dataclass
class Surf:
    """The hits of one material: world point, footprint (m), face axis, box id."""

    p: tuple[np.ndarray, np.ndarray, np.ndarray]  # world point x, y, z, each (n,) float32
    fp: np.ndarray  # (n,)
    ax: np.ndarray  # (n,) int8 axis of the face normal (0 x, 1 y, 2 z; ground: 2)
    obj: np.ndarray  # (n,) int32 (-1 = ground)


Material = Callable[[Surf, S.Scene, np.ndarray, np.ndarray], Albedo]


def _road(s: Surf, sc: S.Scene, lo: np.ndarray, hi: np.ndarray) -> Albedo:
    """Asphalt grain and patches with dashed centre line and optional solid lane lines."""
    x, y, fp, road = s.p[0], s.p[1], s.fp, sc.road
    n = multi_noise(x, y, fp, 0.008)
    g = 0.27 + 0.06 * n + 0.02 * coarse_noise(x * 0.11, y * 0.11, 0.05)
    mark = np.zeros(x.size, np.float32)
    if road.centre_line:  # the dashes only where the line's band covers the pixel at all
        mark = pulse(y, 0.12, fp)
        on = np.flatnonzero(mark)
        mark[on] *= stripes(x.take(on) - 0.5 * road.dash, road.dash + road.gap, road.dash, fp.take(on))
    if road.edge_lines:
        for yc in (road.lane_width, -road.lane_width):
            mark = np.maximum(mark, pulse(y - yc, 0.12, fp))
    on = np.flatnonzero(mark)  # elsewhere the blend below leaves g as it is
    gm, mm = g.take(on), mark.take(on)
    g[on] = gm + (0.78 + 0.1 * np.clip(n.take(on), -1, 1) - gm) * mm
    return outer3(g, (1.0, 1.0, 1.02)), mark > 0.5


def _sidewalk(s: Surf, sc: S.Scene, lo: np.ndarray, hi: np.ndarray) -> Albedo:
    """Paving slabs (0.3 m) with dark joints."""
    x, y, fp = s.p[0], s.p[1], s.fp
    n = multi_noise(x + 300.0, y, fp, 0.01)
    joints = np.maximum(stripes(x, 0.3, 0.012, fp), stripes(y - sc.road.half_width, 0.3, 0.012, fp))
    g = (0.5 + 0.07 * n) * (1.0 - 0.45 * joints)
    return outer3(g, (1.0, 0.96, 0.92)), None


def _kerb(s: Surf, sc: S.Scene, lo: np.ndarray, hi: np.ndarray) -> Albedo:
    """Granite kerb stones."""
    n = noise(s.p[0] * 1.3, s.p[2] * 1.3 + 50.0, s.fp, 0.008)
    return outer3(0.58 + 0.08 * n, (1.0, 1.0, 1.0)), None


def _terrain(s: Surf, sc: S.Scene, lo: np.ndarray, hi: np.ndarray) -> Albedo:
    """Grass behind the sidewalk."""
    n = multi_noise(s.p[0], s.p[1] + 777.0, s.fp, 0.012)
    return outer3(1.0 + 0.35 * n, (0.22, 0.3, 0.12)), None


def _face_coords(s: Surf, sc: S.Scene) -> tuple[np.ndarray, np.ndarray]:
    """Surface coordinates (a, b) of box faces (horizontal, vertical), with per-box offsets."""
    a = np.where(s.ax == 0, s.p[1], s.p[0])
    a += sc.tex_off[:, 0].take(s.obj)
    b = np.where(s.ax != 2, s.p[2], s.p[1])
    b += sc.tex_off[:, 1].take(s.obj)
    return a, b


def _facade(s: Surf, sc: S.Scene, lo: np.ndarray, hi: np.ndarray) -> Albedo:
    """Plaster or brick walls with a centred window grid on vertical faces."""
    o, p, fp = s.obj, s.p, s.fp
    a, b = _face_coords(s, sc)
    z = p[2]
    alb = mul_cols(rows(sc.color, o), 1.0 + 0.08 * multi_noise(a, b, fp, 0.012))
    if sc.style[o[0]] == S.BRICK:
        ri = np.floor(z * np.float32(1.0 / 0.075)).astype(np.int32)  # brick course
        ab = (ri & 1).astype(np.float32)
        ab *= np.float32(0.12)  # every other course shifted by half a brick
        ab += a
        mortar = stripes(z, 0.075, 0.012, fp)
        np.maximum(mortar, stripes(ab, 0.24, 0.012, fp), out=mortar)
        h = np.floor(ab * np.float32(1.0 / 0.24)).astype(np.int32).view(np.uint32)
        h *= np.uint32(73856093)
        h ^= ri.view(np.uint32) * np.uint32(19349663)
        h ^= h >> np.uint32(13)
        h *= np.uint32(1274126177)
        jit = (h & np.uint32(0xFFFF)).astype(np.float32)  # per-brick brightness jitter
        jit *= np.float32(0.25 / 65535.0)
        jit -= np.float32(0.125)
        jit *= np.clip(1.0 - fp * np.float32(20.0), 0.0, 1.0)  # fades out once bricks are sub-pixel
        jit += np.float32(1.0)
        jit *= 1 - mortar
        add_cols(mul_cols(alb, jit), mortar * np.float32(0.72))
    has = (sc.windows[:, 0].take(o) > 0) & (s.ax != 2)
    if has.any():
        _windows(alb, has, a, p, fp, o, s.ax, sc.windows, lo, hi)
    return alb, None


def _window_table(win: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-box float32 window parameters, as two tables of power-of-two row sizes (fast
    gathers): (n, 8) the first window centre along x (for faces along x) and along y (faces
    along y), spacing, storey height, window centre height within a storey, roof height and
    the half extents (+ 0.1 m frame margin) of a window across and up; (n, 4) window width,
    height, storey height and window centre height. The grid is centred on the face."""
    sx, fh, ww, wh, sill = (win[:, i].astype(np.float64) for i in range(5))
    with np.errstate(divide="ignore", invalid="ignore"):
        ox = lo[:, 0] + np.where(sx > 0, 0.5 * np.mod(hi[:, 0] - lo[:, 0], sx), 0.0) + 0.5 * sx
        oy = lo[:, 1] + np.where(sx > 0, 0.5 * np.mod(hi[:, 1] - lo[:, 1], sx), 0.0) + 0.5 * sx
    zmid = sill + 0.5 * wh
    tab = np.stack([ox, oy, sx, fh, zmid, hi[:, 2] + 0.01, ww, wh], 1).astype(np.float32)
    tab[:, 6:] *= np.float32(0.5)
    tab[:, 6:] += np.float32(0.1)
    return tab, np.stack([ww, wh, fh, zmid], 1).astype(np.float32)


def _windows(alb: np.ndarray, has: np.ndarray, a: np.ndarray, p, fp: np.ndarray, o: np.ndarray,
             ax: np.ndarray, win: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> None:
    """Paint a centred grid of framed dark windows onto facade pixels `has` (in place);
    win is the per-box window table (spacing, storey height, width, height, sill).

    The window coordinates are computed for every facade pixel (boxes without windows give
    nan and drop out with `has`); only the pixels near a window are then shaded."""
    near_tab, win_tab = _window_table(win, lo, hi)
    tab = near_tab.view("V32").ravel().take(o).view(np.float32).reshape(-1, 8)
    sx, fh, zmid, roof, hx, hz = (tab[:, i] for i in range(2, 8))
    zh = p[2]
    with np.errstate(divide="ignore", invalid="ignore"):
        ac = np.where(ax != 0, p[0] - tab[:, 0], p[1] - tab[:, 1])
        ac /= sx  # window column coordinate: centres at integers
        ac -= np.floor(ac + np.float32(0.5))
        ac *= sx
        storey = np.floor(zh / fh)
        zc = zh - storey * fh  # height within the storey
        zc -= zmid
        # only pixels near a window (frame + footprint margin) on a storey below the roof need them
        near = np.abs(ac) < hx + fp
        near &= np.abs(zc) < hz + fp
        storey += np.float32(1.0)
        storey *= fh
        near &= storey <= roof
    near &= has
    idx = np.flatnonzero(near)
    if not idx.size:
        return
    ac, zc, f, zh = (v.take(idx) for v in (ac, zc, fp, zh))
    t2 = win_tab.view("V16").ravel().take(o.take(idx)).view(np.float32).reshape(-1, 4)
    ww, wh, fh, zmid = (t2[:, i] for i in range(4))
    cov = pulse(ac, ww, f) * pulse(zc, wh, f)
    frame = pulse(ac, ww + np.float32(0.16), f) * pulse(zc, wh + np.float32(0.16), f) - cov
    glass = 0.1 + 0.05 * coarse_noise(a.take(idx), zh, 0.1) + 0.05 * (zc + zmid) / fh
    sub = mul_cols(rows(alb, idx), 1 - cov - frame)
    cg = cov * glass
    frame *= np.float32(0.85)
    for c, tint in enumerate((0.8, 0.9, 1.0)):
        sub[:, c] += cg * np.float32(tint) + frame
    put_rows(alb, idx, sub)


def _noisy(contrast: float, texel: float, sa: float = 1.0, sb: float = 1.0, multi: bool = False) -> Material:
    """Base colour modulated by (multi-)noise of the face coordinates."""

    def f(s: Surf, sc: S.Scene, lo: np.ndarray, hi: np.ndarray) -> Albedo:
        a, b = _face_coords(s, sc)
        fn = multi_noise if multi else noise
        n = fn(a * sa, b * sb, s.fp * max(sa, sb), texel)
        return mul_cols(rows(sc.color, s.obj), np.clip(1.0 + contrast * n, 0.15, 3.0)), None

    return f


def _paint(s: Surf, sc: S.Scene, lo: np.ndarray, hi: np.ndarray) -> Albedo:
    """Car body: low-texture paint, dark bumper band, wheels on the side faces."""
    a, b = _face_coords(s, sc)
    o, p, fp = s.obj, s.p, np.maximum(s.fp, 1e-3)
    base = mul_cols(rows(sc.color, o), 1.0 + 0.05 * noise(a, b, fp, 0.01))
    x0, x1 = lo[:, 0], hi[:, 0]
    centres = np.stack([0.82 * x0 + 0.18 * x1, 0.18 * x0 + 0.82 * x1], 1).astype(np.float32)
    wheel = np.zeros(o.size, np.float32)
    side = np.flatnonzero((s.ax == 1) & (p[2] < np.float32(0.66) + fp))  # only there can wheels be
    if side.size:
        os_, xs, zs, fs = o.take(side), p[0].take(side), p[2].take(side) - np.float32(0.33), fp.take(side)
        zs *= zs
        w = None
        for c in range(2):
            dx = xs - centres[:, c].take(os_)
            dx *= dx
            dx += zs
            r = np.sqrt(dx, out=dx)
            cov = (np.float32(0.33) - r) / fs
            w = cov if w is None else np.maximum(w, cov, out=w)
        w += np.float32(0.5)
        wheel[side] = np.clip(w, 0.0, 1.0, out=w)
    dark = np.maximum(wheel, 0.6 * np.clip((0.4 - p[2]) / fp + 0.5, 0, 1))
    return add_cols(mul_cols(base, 1 - dark), 0.06 * dark), None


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


#: outward normals of the codes 0..5 (box faces) and 6 (horizontal ground, +z)
_CODE_NORMALS = np.array([[-1, 0, 0], [1, 0, 0], [0, -1, 0], [0, 1, 0], [0, 0, -1], [0, 0, 1], [0, 0, 1]],
                         np.float32)


def shade(hits: Hits, rays: np.ndarray, origin: np.ndarray, pixel_angle: float, sc: S.Scene,
          lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Linear RGB (R, C, 3) float32 (before the per-frame gain and tint) and refined class ids
    (lane markings) of a hit grid.

    lo/hi are the world boxes at this time; rays the (R * C, 4) float32 ray grid from world
    point `origin` (dx, dy, dz, ray length). Pixels are grouped by material (a uint8 key: box
    style + 16, or the ground class) and every group is lit and shaded on its own gathered
    pixels."""
    shape = hits.t.shape
    t = hits.t.ravel()
    rv4 = np.ascontiguousarray(rays, np.float32).view("V16").ravel()
    obj_all = hits.obj.ravel()
    code_all = hits.code.ravel()
    out_cls = hits.cls.ravel().copy()
    style = np.append(sc.style.astype(np.uint8) + np.uint8(16), np.uint8(255))  # index -1: ground
    key = style.take(obj_all)
    np.copyto(key, out_cls, where=key == 255)  # ground and sky: their class id (sky = 0)
    rgb = np.empty((t.size, 4), np.float32)  # RGB + an unused 4th float: 16-byte scatters
    light = sc.light
    amb = float(light["ambient"])
    lam = np.maximum(_CODE_NORMALS @ light["sun"].astype(np.float32), np.float32(0.0))
    lut = (amb + (1.0 - amb) * 1.1 * lam).astype(np.float32)  # Lambert + ambient per face code
    o32 = origin.astype(np.float32)
    pa = np.float32(pixel_angle)
    for g in [*range(S.TERRAIN + 1), *range(16, 16 + len(_BOX))]:  # few groups: a scan each beats a sort
        idx = np.flatnonzero(key == g)
        if not idx.size:
            continue
        q = rv4.take(idx).view(np.float32).reshape(-1, 4)
        hd = (q[:, 0], q[:, 1], q[:, 2])
        if g == S.SKY:
            sk = np.empty((idx.size, 4), np.float32)
            sk[:, :3] = sky(*hd, light["sky_off"])
            put_rows(rgb, idx, sk)
            continue
        th = t.take(idx)
        p = tuple(th * c + o for c, o in zip(hd, o32))
        obj = obj_all.take(idx)
        if g >= 16:  # box faces
            code = code_all.take(idx)
            ax = np.right_shift(code, np.int8(1))
            dax = np.where(ax == 2, hd[2], np.where(ax == 1, hd[1], hd[0]))
        elif g == S.KERB:  # vertical kerb faces look back at the road (against the ray's y)
            ax = np.ones(idx.size, np.int8)
            code = np.where(hd[1] > 0, np.int8(2), np.int8(3))
            dax = hd[1]
        else:  # horizontal ground
            ax = np.full(idx.size, 2, np.int8)
            code = None
            dax = hd[2]
        dli = q[:, 3]
        cos = np.abs(dax)
        cos /= dli
        np.maximum(cos, np.float32(0.03), out=cos)
        fp = np.multiply(th, dli)
        fp *= pa
        fp /= np.sqrt(cos, out=cos)
        fn = _GROUND.get(int(g)) if g < 16 else _BOX[int(g) - 16]
        if fn is None:
            alb, mark = np.full((idx.size, 4), 0.5, np.float32), None
        else:
            alb, mark = fn(Surf(p=p, fp=fp, ax=ax, obj=obj), sc, lo, hi)
        if code is None:
            f = np.full(idx.size, lut[6], np.float32)
        else:
            f = lut.take(code)
            # darkening at the foot of vertical faces
            occl = np.exp(p[2] * np.float32(-2.0))
            occl *= np.float32(-0.3)
            occl += np.float32(1.0)
            if g >= 16:
                np.copyto(occl, np.float32(1.0), where=ax == 2)
            f *= occl
        alb = np.ascontiguousarray(alb, np.float32)
        mul_cols(alb, f)
        put_rows(rgb, idx, alb)
        if mark is not None:
            out_cls[idx[mark]] = S.LANE
    return rgb.reshape(shape + (4,))[..., :3], out_cls.reshape(shape)
