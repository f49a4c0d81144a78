"""Band-limited procedural texture: one periodic 1/f noise tile with a flat mip pyramid.

Lookups are trilinear (bilinear on the two mip levels bracketing the pixel footprint), so
surfaces keep their fine grain near the camera and fade to their mean far away instead of
aliasing: the left and right views then see the same texture, as a real camera would.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

TILE = 1024  # texels per side of mip level 0


@lru_cache(maxsize=2)
def noise_pyramid(seed: int = 12345) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(texel quads, level offsets, level sizes) of a periodic zero-mean unit-std 1/f tile.

    Quads hold, for texel (i, j) of every mip level, the four texels (i, j), (i, j+1),
    (i+1, j), (i+1, j+1) (periodic), so a bilinear lookup is a single 16-byte gather."""
    rng = np.random.default_rng(seed)
    fy = np.fft.fftfreq(TILE)[:, None]
    fx = np.fft.rfftfreq(TILE)[None, :]
    f = np.sqrt(fx * fx + fy * fy)
    f[0, 0] = 1.0
    amp = f ** -0.8  # pink-ish: strong coarse structure and plenty of fine grain
    amp[0, 0] = 0.0
    spec = amp * np.exp(2j * np.pi * rng.random(amp.shape))
    tile = np.fft.irfft2(spec, s=(TILE, TILE))
    tile = (tile - tile.mean()) / tile.std()
    levels = [tile.astype(np.float32)]
    while levels[-1].shape[0] > 1:
        a = levels[-1]
        levels.append(0.25 * (a[0::2, 0::2] + a[1::2, 0::2] + a[0::2, 1::2] + a[1::2, 1::2]))
    sizes = np.array([lv.shape[0] for lv in levels], np.int64)
    offsets = np.concatenate([[0], np.cumsum(sizes * sizes)[:-1]]).astype(np.int64)
    quads = []
    for lv in levels:
        right = np.roll(lv, -1, axis=1)
        quads.append(np.stack([lv, right, np.roll(lv, -1, axis=0), np.roll(right, -1, axis=0)], -1).reshape(-1, 4))
    return np.ascontiguousarray(np.concatenate(quads), np.float32).view("V16").ravel(), offsets, sizes


def _bilinear(quads: np.ndarray, off: np.ndarray, size: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Periodic bilinear lookup at level coordinates (x, y) (texel centres at integers)."""
    x0 = np.floor(x)
    y0 = np.floor(y)
    fx = x - x0
    fy = y - y0
    m = size - 1
    iy = y0.astype(np.int32)
    iy &= m
    iy *= size
    iy += off
    ix = x0.astype(np.int32)
    ix &= m
    iy += ix
    q = quads.take(iy).view(np.float32).reshape(-1, 4)
    top = q[:, 0] + (q[:, 1] - q[:, 0]) * fx
    bot = q[:, 2] + (q[:, 3] - q[:, 2]) * fx
    top += (bot - top) * fy
    return top


def noise(s: np.ndarray, t: np.ndarray, footprint: np.ndarray, texel: float) -> np.ndarray:
    """Unit-std noise at surface coordinates (s, t) in metres, filtered to the footprint (m).

    texel is the size (m) of one level-0 texel; the tile repeats every TILE * texel metres.
    Trilinear: bilinear on the two mip levels around log2(footprint / texel)."""
    flat, offsets, sizes = noise_pyramid()
    inv = np.float32(1.0 / texel)
    x = s.astype(np.float32) * inv
    y = t.astype(np.float32) * inv
    lod = np.log2(np.maximum(footprint.astype(np.float32) * inv, np.float32(1.0)))
    top = len(sizes) - 1
    l0 = np.minimum(lod.astype(np.int32), top)
    frac = np.where(l0 >= top, np.float32(0.0), lod - l0.astype(np.float32))
    l1 = np.minimum(l0 + 1, top)
    scales = np.ldexp(np.float32(1.0), -np.arange(top + 1)).astype(np.float32)
    off32, size32 = offsets.astype(np.int32), sizes.astype(np.int32)
    out = None
    for lv in (l0, l1):
        sc = scales[lv]
        val = _bilinear(flat, off32[lv], size32[lv], x * sc - 0.5, y * sc - 0.5)
        out = val if out is None else out + (val - out) * frac
    return out


def coarse_noise(s: np.ndarray, t: np.ndarray, texel: float) -> np.ndarray:
    """Low-frequency unit-std noise (one bilinear lookup on mip level 3, no filtering)."""
    flat, offsets, sizes = noise_pyramid()
    inv = np.float32(1.0 / texel)
    lv = 3
    return _bilinear(flat, np.int32(offsets[lv]), np.int32(sizes[lv]), s.astype(np.float32) * inv,
                     t.astype(np.float32) * inv) * np.float32(2.0)


def multi_noise(s: np.ndarray, t: np.ndarray, footprint: np.ndarray, texel: float) -> np.ndarray:
    """Fine filtered noise plus an incommensurate coarse layer, so no repetition is visible."""
    return 0.75 * noise(s, t, footprint, texel) + 0.4 * coarse_noise(s * 0.37 + 91.0, t * 0.37, texel * 23.0)


def _line_integral(x: np.ndarray, period, width) -> np.ndarray:
    """Antiderivative of the periodic indicator of lines [0, width) + k * period."""
    k = np.floor(x / period)
    return k * width + np.minimum(x - k * period, width)


def stripes(coord: np.ndarray, period: float | np.ndarray, width: float | np.ndarray,
            footprint: np.ndarray) -> np.ndarray:
    """Box-filtered coverage in [0, 1] of lines of `width` (m) centred on multiples of `period`,
    seen through a pixel footprint (m): the exact mean of the line indicator over the footprint
    (difference of its antiderivative), for any footprint."""
    fp = np.maximum(footprint, np.float32(1e-4))
    x = coord + 0.5 * width
    hi = _line_integral(x + 0.5 * fp, period, width)
    lo = _line_integral(x - 0.5 * fp, period, width)
    return (hi - lo) / fp


def pulse(coord: np.ndarray, width: float | np.ndarray, footprint: np.ndarray) -> np.ndarray:
    """Box-filtered coverage of a single band |coord| < width / 2 (no repetition)."""
    fp = np.maximum(footprint, np.float32(1e-4))
    d = np.abs(coord)
    hi = np.minimum(d + 0.5 * fp, 0.5 * width)
    lo = np.maximum(d - 0.5 * fp, -0.5 * width)
    return np.maximum(hi - lo, np.float32(0.0)) / fp
