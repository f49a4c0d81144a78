"""One camera view of a frame: rays, box culling, then the compiled ray cast and shading."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .raycast import _boxes, _cull, native, project_bounds
from .rig import Intrinsics
from .scene import Scene

MAX_RANGE = 300.0  # boxes further than this from the camera are not considered


@dataclass
class View:
    """Rendered camera: linear RGB before `gain`, depth Z (inf = none), class ids, and the
    per-channel gain (frame gain drift x drive tint) that the tone mapping applies."""

    rgb: np.ndarray
    depth: np.ndarray
    cls: np.ndarray
    gain: np.ndarray


def camera_rects(lo: np.ndarray, hi: np.ndarray, r_world_cam: np.ndarray, k: Intrinsics):
    """Pixel rectangles (r0, r1, c0, c1) of boxes (relative to the camera), their indices and
    a lower bound of their depth (the nearest corner's camera z, at least 0: rays have z = 1,
    so a hit's ray parameter is its depth, and depth is linear over the convex box)."""
    near = np.abs(np.maximum(np.abs(lo[:, 0]), np.abs(hi[:, 0]))) < MAX_RANGE
    ids = np.nonzero(near)[0]
    u0, u1, v0, v1, ok = project_bounds(lo[ids], hi[ids], r_world_cam.T)
    c0 = np.floor(u0 * k.f + k.cx - 1.0) - 1
    c1 = np.ceil(u1 * k.f + k.cx - 1.0) + 2
    r0 = np.floor(v0 * k.f + k.cy - 1.0) - 1
    r1 = np.ceil(v1 * k.f + k.cy - 1.0) + 2
    with np.errstate(invalid="ignore"):
        c0 = np.clip(np.nan_to_num(c0, neginf=0, posinf=0), 0, k.width)
        c1 = np.clip(np.nan_to_num(c1, neginf=0, posinf=0), 0, k.width)
        r0 = np.clip(np.nan_to_num(r0, neginf=0, posinf=0), 0, k.height)
        r1 = np.clip(np.nan_to_num(r1, neginf=0, posinf=0), 0, k.height)
    keep = ok & (c1 > c0) & (r1 > r0)
    rects = np.stack([r0, r1, c0, c1], axis=1)[keep].astype(np.int64)
    ids = ids[keep]
    zc = r_world_cam[:, 2]  # camera z axis in the world
    zmin = np.minimum(lo[ids] * zc, hi[ids] * zc).sum(1)  # min of the linear z over the box
    return rects, ids, np.maximum(zmin, 0.0).astype(np.float32)


def view_rays(r_world_cam: np.ndarray, rays_cam: np.ndarray, ray_len: np.ndarray) -> np.ndarray:
    """The z = 1 camera rays rotated to world axes, packed per pixel as (H, W, 4) float32
    (dx, dy, dz, length). They are the same for every camera with this rotation: both cameras
    of the rectified rig share them."""
    r = r_world_cam.astype(np.float32)
    u, v = rays_cam[0, :, 0][None, :], rays_cam[:, 0, 1][:, None]
    packed = np.empty(rays_cam.shape[:2] + (4,), np.float32)
    for c in range(3):
        packed[..., c] = r[c, 0] * u + r[c, 1] * v + r[c, 2]
    packed[..., 3] = ray_len
    return packed


def render_view(
    scene: Scene,
    native_scene,
    lo: np.ndarray,
    hi: np.ndarray,
    centre: np.ndarray,
    r_world_cam: np.ndarray,
    k: Intrinsics,
    gain: float,
    rays: np.ndarray,
) -> View:
    """Ray-cast and shade the camera at world position `centre` with rotation R_world_cam.

    lo/hi are the world boxes at this frame's time, native_scene = shading.native_scene(scene)
    and rays = view_rays(r_world_cam, ...). One call of the compiled core casts (ground,
    then the culled boxes nearest first) and shades every pixel."""
    rects, ids, bound = camera_rects(lo - centre, hi - centre, r_world_cam, k)
    rgb, depth, cls = native().render_view(
        native_scene, rays, np.asarray(centre, np.float64), *_boxes(lo, hi), *_cull(rects, ids, bound), 1.0 / k.f
    )
    # rays have camera z = 1, so the ray parameter is the depth Z
    return View(rgb=rgb, depth=depth, cls=cls, gain=scene.light["tint"] * np.float32(gain))
