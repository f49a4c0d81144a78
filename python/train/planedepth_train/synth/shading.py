"""Materials and lighting: turns ray hits into a linear RGB image (compiled).

Every pattern (asphalt grain, lane markings, paving joints, bricks, windows, wheels) is a
function of the 3-D surface point, filtered to the pixel footprint, so both cameras and all
frames see the same surface texture; lighting is Lambert with a per-drive sun, an ambient
term and a slow per-frame gain drift (no cast shadows). The per-pixel work is compiled
(crates/planedepth-synth/src/shading.rs, one call per camera view: camera.render_view); this
module hands a drive's scene to it once.
"""

from __future__ import annotations

import numpy as np

from . import scene as S
from .raycast import native
from .texture import tables


def native_scene(sc: S.Scene):
    """The compiled form (planedepth_synth.Scene) of a drive's scene: road, per-box class,
    style, albedo, texture offsets and window grids, light (sun, ambient, sky offset)."""
    c = np.ascontiguousarray
    return native().Scene(
        tables(),
        sc.road,
        c(sc.cls, np.uint8),
        c(sc.style, np.uint8),
        c(sc.color, np.float32),
        c(sc.tex_off, np.float32),
        c(sc.windows, np.float32),
        sc.light,
    )
