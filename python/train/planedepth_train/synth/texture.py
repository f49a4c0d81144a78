"""Band-limited procedural texture: one periodic 1/f noise tile with a flat mip pyramid.

Lookups are trilinear (bilinear on the two mip levels bracketing the pixel footprint), so
surfaces keep their fine grain near the camera and fade to their mean far away instead of
aliasing: the left and right views then see the same texture, as a real camera would.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

TILE = 1024  # texels per side of mip level 0


def _tile(seed: int) -> np.ndarray:
    """A periodic zero-mean unit-std 1/f noise tile of TILE x TILE texels."""
    rng = np.random.default_rng(seed)
    fy = np.fft.fftfreq(TILE)[:, None]
    fx = np.fft.rfftfreq(TILE)[None, :]
    f = np.sqrt(fx * fx + fy * fy)
    f[0, 0] = 1.0
    amp = f ** -0.8  # pink-ish: strong coarse structure and plenty of fine grain
    amp[0, 0] = 0.0
    spec = amp * np.exp(2j * np.pi * rng.random(amp.shape))
    tile = np.fft.irfft2(spec, s=(TILE, TILE))
    return (tile - tile.mean()) / tile.std()


def _cell_coeffs(c00: np.ndarray, c01: np.ndarray, c10: np.ndarray, c11: np.ndarray) -> list[np.ndarray]:
    """Bilinear coefficients (a, b, c, d) of a cell: value = a + b fx + fy (c + d fx)."""
    return [c00, c01 - c00, c10 - c00, c11 - c10 - c01 + c00]


@lru_cache(maxsize=2)
def noise_tables(seed: int = 12345) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(trilinear cell table, level offsets, level-3 bilinear table) of the mip pyramid.

    Cell (i, j) of level l (the square between texel centres (i, j) and (i+1, j+1), periodic)
    holds 8 float32: the bilinear coefficients of level l and those of level l+1 (sampled at
    level l's texel centres) minus level l's. Blending the coefficients with the mip fraction
    and evaluating once gives the trilinear value with a single 32-byte gather. (Level l+1 is
    thereby bilinear per level-l cell instead of per level-(l+1) cell: a slightly smoother
    in-between image, the same texture.)"""
    levels = [_tile(seed).astype(np.float64)]
    while levels[-1].shape[0] > 1:
        a = levels[-1]
        levels.append(0.25 * (a[0::2, 0::2] + a[1::2, 0::2] + a[0::2, 1::2] + a[1::2, 1::2]))
    sizes = np.array([lv.shape[0] for lv in levels], np.int64)
    offsets = np.concatenate([[0], np.cumsum(sizes * sizes)[:-1]]).astype(np.intp)

    def corners(lv: np.ndarray) -> list[np.ndarray]:
        right = np.roll(lv, -1, axis=1)
        return [lv, right, np.roll(lv, -1, axis=0), np.roll(right, -1, axis=0)]

    cells = []
    for i, lv in enumerate(levels):
        own = _cell_coeffs(*corners(lv))
        if i + 1 < len(levels):
            # level l+1 at level l's texel centres i: coordinate i / 2 - 1/4 on level l+1
            up = np.repeat(np.repeat(levels[i + 1], 2, axis=0), 2, axis=1)
            n = lv.shape[0]
            if n > 2:
                nb = np.roll(up, 2, axis=0)  # the coarse texel before / after, per parity
                na = np.roll(up, -2, axis=0)
                par = (np.arange(n) % 2 == 0)[:, None]
                up = 0.75 * up + 0.25 * np.where(par, nb, na)
                nb, na = np.roll(up, 2, axis=1), np.roll(up, -2, axis=1)
                up = 0.75 * up + 0.25 * np.where(par.T, nb, na)
            nxt = [b - a for a, b in zip(own, _cell_coeffs(*corners(up)))]
        else:
            nxt = [np.zeros_like(lv)] * 4
        cells.append(np.stack(own + nxt, -1).reshape(-1, 8))
    table = np.ascontiguousarray(np.concatenate(cells), np.float32).view("V32").ravel()
    lv3 = np.ascontiguousarray(np.stack(_cell_coeffs(*corners(levels[3])), -1), np.float32)
    return table, offsets, lv3.reshape(-1, 4).view("V16").ravel()


def _cell(x: np.ndarray, y: np.ndarray, mask, shift, off: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cell index (periodic) and fractions of level coordinates (x, y) (texel centres at integers).

    The index arithmetic runs in int32 (half the memory traffic of intp); adding the intp
    level offset `off` (None: 0) widens it once for take()."""
    x0 = np.floor(x)
    y0 = np.floor(y)
    fx = np.subtract(x, x0, out=x)
    fy = np.subtract(y, y0, out=y)
    iy = y0.astype(np.int32)
    iy &= mask
    iy <<= shift
    ix = x0.astype(np.int32)
    ix &= mask
    iy |= ix
    return (iy if off is None else np.add(iy, off, dtype=np.intp)), fx, fy


def _eval(c: np.ndarray, fx: np.ndarray, fy: np.ndarray) -> np.ndarray:
    """a + b fx + fy (c + d fx) from an (n, 4) coefficient view."""
    out = c[:, 3] * fx
    out += c[:, 2]
    out *= fy
    out += c[:, 0]
    t = c[:, 1] * fx
    out += t
    return out


def noise(s: np.ndarray, t: np.ndarray, footprint: np.ndarray, texel: float) -> np.ndarray:
    """Unit-std noise at surface coordinates (s, t) in metres, filtered to the footprint (m).

    texel is the size (m) of one level-0 texel; the tile repeats every TILE * texel metres.
    Trilinear: bilinear on the two mip levels around the footprint's level of detail, whose
    fraction is log2 linearised between powers of two (frexp mantissa)."""
    table, offsets, _ = noise_tables()
    top = len(offsets) - 1
    inv = np.float32(1.0 / texel)
    v = np.multiply(footprint, inv, dtype=np.float32)
    np.clip(v, np.float32(1.0), np.float32(2.0 ** top), out=v)
    m, e = np.frexp(v)  # v = m 2^e, m in [0.5, 1): level e - 1, fraction 2 m - 1
    frac = m * np.float32(2.0)
    frac -= np.float32(1.0)
    lv = e - 1
    scale = np.ldexp(inv, np.negative(lv, out=e))  # inv / 2^lv, exact: (s inv) 2^-lv = s (inv 2^-lv)
    x = np.multiply(s, scale, dtype=np.float32)
    x -= np.float32(0.5)
    y = np.multiply(t, scale, dtype=np.float32)
    y -= np.float32(0.5)
    shift = np.int32(10) - lv
    mask = np.right_shift(np.int32(TILE - 1), lv)
    iy, fx, fy = _cell(x, y, mask, shift, offsets.take(lv))
    q = table.take(iy).view(np.float32).reshape(-1, 8)
    # blended coefficients column by column (numpy broadcasts over a length-4 axis slowly)
    c = [np.multiply(q[:, 4 + k], frac) for k in range(4)]
    for k in range(4):
        c[k] += q[:, k]
    out = c[3] * fx
    out += c[2]
    out *= fy
    out += c[0]
    c[1] *= fx
    out += c[1]
    return out


def coarse_noise(s: np.ndarray, t: np.ndarray, texel: float) -> np.ndarray:
    """Low-frequency unit-std noise (one bilinear lookup on mip level 3, no filtering)."""
    lv3 = noise_tables()[2]
    inv = np.float32(1.0 / texel)
    iy, fx, fy = _cell(np.multiply(s, inv, dtype=np.float32), np.multiply(t, inv, dtype=np.float32), np.int32(TILE // 8 - 1),
                       np.int32(7), None)
    out = _eval(lv3.take(iy).view(np.float32).reshape(-1, 4), fx, fy)
    out *= np.float32(2.0)
    return out


def multi_noise(s: np.ndarray, t: np.ndarray, footprint: np.ndarray, texel: float) -> np.ndarray:
    """Fine filtered noise plus an incommensurate coarse layer, so no repetition is visible."""
    out = noise(s, t, footprint, texel)
    out *= np.float32(0.75)
    c = coarse_noise(s * np.float32(0.37) + np.float32(91.0), t * np.float32(0.37), texel * 23.0)
    c *= np.float32(0.4)
    out += c
    return out


def _line_integral(x: np.ndarray, period, width) -> np.ndarray:
    """Antiderivative of the periodic indicator of lines [0, width) + k * period."""
    k = np.floor(x * (1.0 / period) if np.isscalar(period) else x / period)
    r = k * period
    np.subtract(x, r, out=r)
    np.minimum(r, width, out=r)
    k *= width
    k += r
    return k


def stripes(coord: np.ndarray, period: float | np.ndarray, width: float | np.ndarray,
            footprint: np.ndarray) -> np.ndarray:
    """Box-filtered coverage in [0, 1] of lines of `width` (m) centred on multiples of `period`,
    seen through a pixel footprint (m): the exact mean of the line indicator over the footprint
    (difference of its antiderivative), for any footprint."""
    fp = np.maximum(footprint, np.float32(1e-4))
    half = fp * np.float32(0.5)
    x = coord + (0.5 * width if np.isscalar(width) else np.float32(0.5) * width)
    hi = _line_integral(x + half, period, width)
    hi -= _line_integral(np.subtract(x, half, out=x), period, width)
    hi /= fp
    return hi


def pulse(coord: np.ndarray, width: float | np.ndarray, footprint: np.ndarray) -> np.ndarray:
    """Box-filtered coverage of a single band |coord| < width / 2 (no repetition)."""
    fp = np.maximum(footprint, np.float32(1e-4))
    d = np.abs(coord)
    hi = np.minimum(d + 0.5 * fp, 0.5 * width)
    lo = np.maximum(d - 0.5 * fp, -0.5 * width)
    return np.maximum(hi - lo, np.float32(0.0)) / fp
