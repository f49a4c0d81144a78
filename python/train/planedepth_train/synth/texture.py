"""Band-limited procedural texture: one periodic 1/f noise tile with a flat mip pyramid.

This module builds the tables (numpy FFT, once per process); the lookups are compiled
(crates/planedepth-synth/src/texture.rs, called by the shader). They are trilinear
(bilinear on the two mip levels bracketing the pixel footprint), so surfaces keep their fine
grain near the camera and fade to their mean far away instead of aliasing: the left and
right views then see the same texture, as a real camera would.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from .raycast import native

TILE = 1024  # texels per side of mip level 0


def _tile(seed: int) -> np.ndarray:
    """A periodic zero-mean unit-std 1/f noise tile of TILE x TILE texels."""
    rng = np.random.default_rng(seed)
    fy = np.fft.fftfreq(TILE)[:, None]
    fx = np.fft.rfftfreq(TILE)[None, :]
    f = np.sqrt(fx * fx + fy * fy)
    f[0, 0] = 1.0
    amp = f**-0.8  # pink-ish: strong coarse structure and plenty of fine grain
    amp[0, 0] = 0.0
    spec = amp * np.exp(2j * np.pi * rng.random(amp.shape))
    tile = np.fft.irfft2(spec, s=(TILE, TILE))
    return (tile - tile.mean()) / tile.std()


def _cell_coeffs(c00: np.ndarray, c01: np.ndarray, c10: np.ndarray, c11: np.ndarray) -> list[np.ndarray]:
    """Bilinear coefficients (a, b, c, d) of a cell: value = a + b fx + fy (c + d fx)."""
    return [c00, c01 - c00, c10 - c00, c11 - c10 - c01 + c00]


def noise_tables(seed: int = 12345) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(trilinear cell table (n, 8) float32, level offsets (11,) int64, level-3 bilinear table
    (128 * 128, 4) float32) of the mip pyramid.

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
    table = np.ascontiguousarray(np.concatenate(cells), np.float32)
    lv3 = np.ascontiguousarray(np.stack(_cell_coeffs(*corners(levels[3])), -1), np.float32)
    return table, offsets.astype(np.int64), lv3.reshape(-1, 4)


@lru_cache(maxsize=1)
def tables():
    """The noise tables handed to the compiled core (planedepth_synth.NoiseTables), once per
    process (the core keeps its own copy)."""
    table, offsets, lv3 = noise_tables()
    return native().NoiseTables(table, offsets, lv3)
