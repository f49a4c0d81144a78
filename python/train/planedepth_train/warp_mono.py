"""The monocular path: per-plane homography warping between the reference frame t and a
source frame s (mono / MS training, `mono.py`; paper supplement "Resizing Cropping
Transformation"). The stereo warps are `warp_reference.py` and `warp_fast.py`.

Everything lives in the *rectified* camera of the network input (the crop), whose world is
w~ = R_C w (supplement Eq. for R_C). There:

- vertical plane k: n~ = (0, 0, 1), delta~ = B f_x W / d_k (the network depth of that plane);
- ground plane j:  n~ = R_C^{-T} (0,1,0) / ||.||, delta~ = h_j / ||R_C^{-T} (0,1,0)||;
- the pose of s relative to t, predicted for the ORIGINAL camera as (R, t) with X_s = R X_t + t,
  is rectified as R~ = R_C R R_C^{-1}, t~ = R_C t (the official code leaves t~ = 0 with its
  PoseNet: `trainer.predict_poses`, an apparent bug; we apply R_C to t);
- H_i = K (R~ + t~ n~_i^T / delta~_i) K^{-1} maps reference pixels to source pixels.

A reference pixel p is valid for plane i when its ray meets the plane in front of camera t
(delta / (n^T K^{-1} p) > 0) and the point is in front of camera s (z_s > 0); with q = H_i p this
is s = n^T K^{-1} p / delta > 0 and q_z > 0 (q_z = z_s * s).

K of the W x H network input: f_x = 0.58 W (the stereo disparity convention of `plane_maps`,
so a plane's homography under the stereo baseline is exactly its disparity shift), f_y = 1.92 (H-1)
and principal point ((W-1)/2, (H-1)/2) (the grid convention, linspace(-1, 1) with
align_corners=True: ground planes land exactly on the rows where `plane_maps` puts them).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from .config import KITTI_FX_NORM, KITTI_FY_NORM, Config
from .planes import ground_heights, vertical_disparities

#: Smallest |n^T K^{-1} p| / z treated as non-degenerate (avoids 0/0 on rays parallel to a plane).
EPS = 1e-7


def intrinsics(batch: int, height: int, width: int, like: torch.Tensor) -> torch.Tensor:
    """[B,3,3] K of the network input (normalised KITTI focal lengths, centre principal point):
    f_x = 0.58 W, f_y = 1.92 (H - 1), c = ((W - 1) / 2, (H - 1) / 2).

    This is the pixel-grid convention of training (pixel centres 0..W-1, linspace(-1, 1) with
    align_corners=True), which puts the ground planes on the rows where `plane_maps` puts them.
    The Rust core's `Intrinsics::kitti` (crates/planedepth-core/src/camera.rs) is monodepth2's
    `KITTIDataset.K` scaled by (W, H) instead: f_y = 1.92 H, c = (W / 2, H / 2). The numbers
    are kept as they are on both sides; they differ by half a pixel of principal point and by
    a factor H / (H - 1) in f_y (0.5 % at H = 192); f_x is the same."""
    k = torch.zeros(batch, 3, 3, dtype=like.dtype, device=like.device)
    k[:, 0, 0] = KITTI_FX_NORM * width
    k[:, 1, 1] = KITTI_FY_NORM * (height - 1)
    k[:, 0, 2] = (width - 1) / 2.0
    k[:, 1, 2] = (height - 1) / 2.0
    k[:, 2, 2] = 1.0
    return k


def rectify_pose(r: torch.Tensor, t: torch.Tensor, rc: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(R~ = R_C R R_C^{-1}, t~ = R_C t) for R [B,3,3], t [B,3], R_C [B,3,3]."""
    r_rect = rc @ r @ torch.linalg.inv(rc)
    t_rect = (rc @ t.unsqueeze(-1)).squeeze(-1)
    return r_rect, t_rect


def rectify_plane(rc: torch.Tensor, n: torch.Tensor, delta: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(n~ = R_C^{-T} n / ||R_C^{-T} n||, delta~ = delta / ||R_C^{-T} n||); rc [B,3,3], n [B,3], delta [B,...]."""
    m = torch.linalg.inv(rc).transpose(-1, -2) @ n.unsqueeze(-1)
    norm = m.squeeze(-1).norm(dim=-1)
    nd = norm.view(-1, *([1] * (delta.dim() - 1)))
    return m.squeeze(-1) / norm.unsqueeze(-1), delta / nd


def plane_parameters(
    cfg: Config, residual: torch.Tensor, rc: torch.Tensor, width: int
) -> tuple[torch.Tensor, torch.Tensor]:
    """(n~ [B,N,3], delta~ [B,N] metres) of every plane in the rectified camera (order as plane_maps)."""
    b = residual.shape[0]
    dv = vertical_disparities(cfg, residual)  # [B,Nv] px
    delta_v = cfg.baseline * KITTI_FX_NORM * width / dv
    n_v = residual.new_tensor([0.0, 0.0, 1.0]).expand(b, cfg.n_vertical, 3)
    if cfg.n_ground_used == 0:
        return n_v.contiguous(), delta_v
    ng = residual.new_tensor([0.0, 1.0, 0.0]).expand(b, 3)
    n_g, delta_g = rectify_plane(rc, ng, ground_heights(cfg, residual))
    n_g = n_g.unsqueeze(1).expand(b, cfg.n_ground_used, 3)
    return torch.cat([n_v, n_g], dim=1), torch.cat([delta_v, delta_g], dim=1)


def plane_homographies(
    k: torch.Tensor, r: torch.Tensor, t: torch.Tensor, n: torch.Tensor, delta: torch.Tensor
) -> torch.Tensor:
    """H_i = K (R + t n_i^T / delta_i) K^{-1}: [B,N,3,3] from K, R [B,3,3], t [B,3], n [B,N,3], delta [B,N]."""
    a = r.unsqueeze(1) + t[:, None, :, None] * n[:, :, None, :] / delta[..., None, None]
    return k.unsqueeze(1) @ a @ torch.linalg.inv(k).unsqueeze(1)


def map_points(
    k: torch.Tensor, r: torch.Tensor, t: torch.Tensor, n: torch.Tensor, delta: torch.Tensor, p: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """(source pixels [B,N,P,2], validity [B,N,P] as 0/1) of reference pixels p [P,2] (x, y)."""
    hom = plane_homographies(k, r, t, n, delta)
    ph = torch.cat([p.t(), torch.ones_like(p[:, :1]).t()])  # [3,P]
    q = hom @ ph  # [B,N,3,P]
    s = (n @ (torch.linalg.inv(k) @ ph)) / delta.unsqueeze(-1)  # [B,N,P]: n^T K^-1 p / delta
    valid = (s > EPS) & (q[:, :, 2] > EPS)
    z = torch.where(q[:, :, 2].abs() > EPS, q[:, :, 2], torch.full_like(q[:, :, 2], EPS))
    return (q[:, :, :2] / z.unsqueeze(2)).transpose(2, 3), valid.to(k.dtype)


def map_pixels(
    k: torch.Tensor, r: torch.Tensor, t: torch.Tensor, n: torch.Tensor, delta: torch.Tensor, height: int, width: int
) -> tuple[torch.Tensor, torch.Tensor]:
    """(source pixel coordinates [B,N,H,W,2] (x, y), validity [B,N,H,W]) of every reference pixel."""
    b = k.shape[0]
    ys, xs = torch.meshgrid(
        torch.arange(height, dtype=k.dtype, device=k.device),
        torch.arange(width, dtype=k.dtype, device=k.device),
        indexing="ij",
    )
    xy, valid = map_points(k, r, t, n, delta, torch.stack([xs.reshape(-1), ys.reshape(-1)], dim=1))
    return xy.reshape(b, -1, height, width, 2), valid.view(b, -1, height, width)


def sample_planes(src: torch.Tensor, xy: torch.Tensor) -> torch.Tensor:
    """src [B,C,H,W] sampled at xy [B,N,H,W,2] pixels: [B,N,C,H,W] (bilinear, border padding,
    align_corners=True with x/(W-1), y/(H-1) normalisation as the stereo warp)."""
    b, c, h, w = src.shape
    n = xy.shape[1]
    g = torch.stack([xy[..., 0] / (w - 1) * 2.0 - 1.0, xy[..., 1] / (h - 1) * 2.0 - 1.0], dim=-1)
    g = g.clamp(-2.0, 2.0).reshape(b, n * h, w, 2)  # all planes stacked along H
    out = F.grid_sample(src, g, mode="bilinear", padding_mode="border", align_corners=True)
    return out.view(b, c, n, h, w).transpose(1, 2)
