"""The crop grid and the quantities of the resize-crop transformation R_C (paper Eq. 6-9).

The grid holds, for every network-input pixel, the normalised (x, y) in [-1, 1] of the ORIGINAL
full image (linspace(-1, 1), i.e. align_corners=True). It is the NPE input and the `grid` input
of the exported model; f_s, g_x0 and g_y0 are read back from it exactly as the official code does.
"""

from __future__ import annotations

import torch

from .config import KITTI_FX_NORM, KITTI_FY_NORM


def full_grid(
    batch: int, height: int, width: int, device: torch.device | str | None = None, dtype: torch.dtype = torch.float32
) -> torch.Tensor:
    """[B, 2, H, W] grid of an uncropped frame (f_s = 1): the eval / stage-2 grid."""
    gx = torch.linspace(-1.0, 1.0, width, device=device, dtype=dtype)
    gy = torch.linspace(-1.0, 1.0, height, device=device, dtype=dtype)
    grid = torch.stack([gx.view(1, width).expand(height, width), gy.view(height, 1).expand(height, width)])
    return grid.unsqueeze(0).expand(batch, 2, height, width).contiguous()


def crop_grid(resized_h: int, resized_w: int, x0: int, y0: int, height: int, width: int) -> torch.Tensor:
    """[2, H, W] grid of the window (x0, y0, width, height) of the full frame resized to
    resized_w x resized_h (official RandomResizeCrop: the resized image's grid, cropped)."""
    if x0 < 0 or y0 < 0 or x0 + width > resized_w or y0 + height > resized_h:
        raise ValueError(f"crop window {width}x{height}+{x0}+{y0} outside the {resized_w}x{resized_h} image")
    g = full_grid(1, resized_h, resized_w)[0]
    return g[:, y0 : y0 + height, x0 : x0 + width].contiguous()


def flip_grid(grid: torch.Tensor) -> torch.Tensor:
    """Grid of the horizontally mirrored image: x negated, then the W axis flipped."""
    g = torch.flip(grid, dims=[-1]).clone()
    g[:, 0] = -g[:, 0]
    return g


def crop_scale(grid: torch.Tensor) -> torch.Tensor:
    """f_s per image [B] = (g_x[..., -1] - g_x[..., 0]) / 2 (first row), the width fraction."""
    return (grid[:, 0, 0, -1] - grid[:, 0, 0, 0]) / 2.0


def crop_centre(grid: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(g_x0, g_y0) per image [B]: the crop centre in original normalised coordinates."""
    gx0 = (grid[:, 0, 0, -1] + grid[:, 0, 0, 0]) / 2.0
    gy0 = (grid[:, 1, -1, 0] + grid[:, 1, 0, 0]) / 2.0
    return gx0, gy0


def rc_matrix(grid: torch.Tensor) -> torch.Tensor:
    """R_C [B, 3, 3] (paper Eq. 6): identity with its last column (-g_x0/(2 f_x), -g_y0/(2 f_y), f_s),
    with normalised KITTI focal lengths (official trainer.predict_poses)."""
    fs = crop_scale(grid)
    gx0, gy0 = crop_centre(grid)
    rc = torch.eye(3, dtype=grid.dtype, device=grid.device).repeat(grid.shape[0], 1, 1)
    rc[:, 0, 2] = -gx0 / (2.0 * KITTI_FX_NORM)
    rc[:, 1, 2] = -gy0 / (2.0 * KITTI_FY_NORM)
    rc[:, 2, 2] = fs
    return rc
