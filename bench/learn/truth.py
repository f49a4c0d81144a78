"""The network outputs that encode the TRUE depth (control 2 of docs/results.md, "Controls").

`truth_heads` builds (logits, sigma, residual) in the network's own parameterisation from a
true left-view depth map: every pixel's logit mass on the plane nearest to its true disparity
(ground pixels: the nearest ground plane of their row; the others: the nearest vertical plane,
in log disparity), each plane's per-image residual set so that the plane's disparity is the
median true disparity of its pixels (the residual is one number per plane and image, so this is
as close as the parameterisation gets), and sigma as sharp as the model allows (0.01).
"""

from __future__ import annotations

import math

import torch

from planedepth_train.config import KITTI_FX_NORM, KITTI_FY_NORM, Config
from planedepth_train.mixture import SIGMA_MIN
from planedepth_train.planes import plane_rows

#: Logit of the true plane (the others get 0): softmax mass 1 - 62 e^-30 ~ 1 for 63 planes.
TRUE_LOGIT = 30.0
#: The residual head is sigmoid - 0.5: open interval (-0.5, 0.5).
R_MAX = 0.4999


def true_disparity(depth: torch.Tensor, cfg: Config, width: int) -> torch.Tensor:
    """Pixel disparity at the network width of metric depth (0 = no GT, sky: disparity 0)."""
    return torch.where(depth > 0, cfg.baseline * KITTI_FX_NORM * width / depth.clamp(min=1e-3), 0.0)


def assign(
    d_rows: torch.Tensor, mask: torch.Tensor, d_true: torch.Tensor, ground: torch.Tensor, nv: int
) -> torch.Tensor:
    """[H,W] plane index nearest (in log disparity) to d_true [H,W]: ground planes for `ground`
    pixels (rows below the horizon), vertical planes for the others."""
    ld = torch.log(d_rows[0].clamp(min=1e-6))  # [N,H,1]
    lt = torch.log(d_true.clamp(min=1e-6))[None]  # [1,H,W]
    cost = (ld - lt).abs()  # [N,H,W]
    big = torch.full_like(cost, math.inf)
    vert = torch.cat([cost[:nv], big[nv:]])
    grnd = torch.where(mask[0].bool(), cost, big)
    grnd = torch.cat([big[:nv], grnd[nv:]])
    best_g = grnd.argmin(0)
    has_g = torch.isfinite(grnd.min(0).values)
    return torch.where(ground & has_g, best_g, vert.argmin(0))


def fit_residual(cfg: Config, idx: torch.Tensor, d_true: torch.Tensor, height: torch.Tensor) -> torch.Tensor:
    """[N] residuals: vertical plane k gets disparity = the median true disparity of its pixels,
    ground plane j the median true camera height of its pixels (clamped to the head's range)."""
    nv, ng = cfg.n_vertical, cfg.n_ground_used
    r = torch.zeros(nv + ng)
    ratio = math.log(cfg.d_min / cfg.d_max)
    for k in range(nv + ng):
        sel = idx == k
        if not bool(sel.any()):
            continue
        if k < nv:
            d = float(d_true[sel].median().clamp(min=1e-6))
            r[k] = (nv - 1) * math.log(d / cfg.d_max) / ratio - k
        else:
            h = float(height[sel].median())
            r[k] = (h - cfg.h_min) * (ng - 1) / (cfg.h_max - cfg.h_min) - (k - nv)
    return r.clamp(-R_MAX, R_MAX)


def camera_height(depth: torch.Tensor, grid: torch.Tensor) -> torch.Tensor:
    """[H,W] the camera height a ground plane through each pixel has (planes.py: Z = h f_y / (g_y/2))."""
    gy = grid[0, 1].clamp(min=1e-7)
    return depth * (gy / 2.0) / KITTI_FY_NORM


def truth_heads(
    cfg: Config, depth: torch.Tensor, ground: torch.Tensor, grid: torch.Tensor, rounds: int = 2
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(logits [1,N,H,W], sigma [1,N,H,W], residual [1,N]) of the true left depth [H,W] (metres,
    0 = sky), true ground [H,W] bool, full grid [1,2,H,W]."""
    _, _, h, w = grid.shape
    d_true = true_disparity(depth, cfg, w)
    height = camera_height(depth, grid)
    residual = torch.zeros(1, cfg.n_planes)
    for _ in range(rounds):  # assign with the current planes, then refit the residuals
        d_rows, mask = plane_rows(cfg, residual, grid, w)
        idx = assign(d_rows, mask, d_true, ground, cfg.n_vertical)
        residual = fit_residual(cfg, idx, d_true, height)[None]
    d_rows, mask = plane_rows(cfg, residual, grid, w)
    idx = assign(d_rows, mask, d_true, ground, cfg.n_vertical)
    logits = torch.zeros(1, cfg.n_planes, h, w)
    logits.scatter_(1, idx[None, None], TRUE_LOGIT)
    sigma = torch.full_like(logits, SIGMA_MIN)
    return logits, sigma, residual
