"""Per-pixel plane disparities and masks (paper Eq. 2-3; official `DepthDecoder.forward`).

Vertical planes: d_k = d_max (d_min/d_max)^((k + r_k)/(N_v - 1)) pixels at the network width W,
constant over the image. Ground planes: height h_j = h_min + (h_max - h_min)(j + r_j)/(N_g - 1)
metres; depth Z_j = f_s h_j f_y / (g_y / 2) with g_y the ORIGINAL-image row of the pixel (the
horizon is the original centre row whatever the crop), disparity B f_x W / Z_j. Rows at or above
the horizon (g_y < 1e-7) are masked and g_y is clamped to 1e-7 there (disparity ~ 0).
"""

from __future__ import annotations

import torch

from .config import KITTI_FX_NORM, KITTI_FY_NORM, Config
from .rectify import crop_scale

#: Official clamp of the original-image row coordinate for the ground planes.
GY_EPS = 1e-7


def vertical_disparities(cfg: Config, residual: torch.Tensor) -> torch.Tensor:
    """[B, N_v] pixel disparities of the vertical planes, residual [B, >= N_v] on the index."""
    k = torch.arange(cfg.n_vertical, dtype=residual.dtype, device=residual.device)
    t = (k + residual[:, : cfg.n_vertical]) / (cfg.n_vertical - 1)
    return cfg.d_max * torch.pow(torch.as_tensor(cfg.d_min / cfg.d_max, dtype=residual.dtype), t)


def ground_heights(cfg: Config, residual: torch.Tensor) -> torch.Tensor:
    """[B, N_g] camera heights in metres of the ground planes."""
    ng = cfg.n_ground_used
    j = torch.arange(ng, dtype=residual.dtype, device=residual.device)
    r = residual[:, cfg.n_vertical : cfg.n_vertical + ng]
    return cfg.h_min + (cfg.h_max - cfg.h_min) * (j + r) / (ng - 1)


def plane_rows(
    cfg: Config, residual: torch.Tensor, grid: torch.Tensor, width: int
) -> tuple[torch.Tensor, torch.Tensor]:
    """(disp [B,N,H,1], mask [B,N,H,1]): the plane maps in row form. Every plane's disparity and
    mask depend on the row only (the grid's y is constant along rows under any resize-crop)."""
    b, _, h, _ = grid.shape
    dv = vertical_disparities(cfg, residual).view(b, -1, 1, 1).expand(b, cfg.n_vertical, h, 1)
    mv = torch.ones_like(dv)
    if cfg.n_ground_used == 0:
        return dv, mv
    gy = grid[:, 1:2, :, :1]  # [B,1,H,1]
    mask_g = (gy >= GY_EPS).to(grid.dtype)
    gy = gy.clamp(min=GY_EPS)
    fs = crop_scale(grid).view(b, 1, 1, 1)
    hj = ground_heights(cfg, residual).view(b, -1, 1, 1)
    depth = fs * hj * KITTI_FY_NORM / (gy / 2.0)
    dg = cfg.baseline * KITTI_FX_NORM * width / depth
    return torch.cat([dv, dg], dim=1), torch.cat([mv, mask_g.expand_as(dg)], dim=1)


def plane_maps(
    cfg: Config, residual: torch.Tensor, grid: torch.Tensor, width: int
) -> tuple[torch.Tensor, torch.Tensor]:
    """(disp [B,N,H,W], mask [B,N,H,W]) for residual [B,N] and grid [B,2,H,W] at network width W."""
    disp, mask = plane_rows(cfg, residual, grid, width)
    shape = (*disp.shape[:3], grid.shape[-1])
    return disp.expand(shape).contiguous(), mask.expand(shape).contiguous()
