"""Monocular and mono+stereo (MS) self-supervision (paper supplement "Monocular Training Results";
monodepth2 auto-mask and minimum reprojection; the official code never released this part).

For each temporal source s in {t-1, t+1} the reference frame t is rebuilt through every plane:
pixel p of frame t samples I_s at H_i p (`warp_mono`), so the plane parameters stay at p
and the per-source mixture Laplace loss is

    l_s(p) = -log( sum_i v_i(p) pi_i(p) exp(-|I_s(H_i p) - I_t(p)| / s_i(p)) / (2 s_i(p)) + 1e-7 ),

pi = softmax(masked logits) * mask, v_i the homography validity. Minimum reprojection takes
min_s l_s(p); the auto-mask keeps p where that minimum is below min_s of the *identity* loss
(the same mixture scoring the un-warped I_s, i.e. every plane static; no gradient). The mono term
is mean(mask * min_s l_s). `ms` adds it to the stereo objective of `losses.stereo_objective`
(one network forward for both).

Scale (pure mono): `mono_scale=pose_prior` rescales the predicted translation to the known
|t| of the item (synthetic poses, or any odometry), `mono_scale=ground` relies on the ground
planes alone (camera height in [h_min, h_max] m). In `ms` the stereo baseline fixes the scale.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from .config import Config
from .losses import MLL_EPS, StereoOutputs, smooth_loss, stereo_objective
from .mixture import SIGMA_MAX, SIGMA_MIN, compose_official
from .models.pose import pose_from_parameters
from .planes import plane_maps
from .rectify import rc_matrix
from .sequence_data import FRAME_IDS
from .stereo_ops import StereoOps
from .warp_mono import intrinsics, map_pixels, plane_parameters, rectify_pose, sample_planes


def scale_report(cfg: Config) -> str:
    """One line saying what fixes the metric scale of this run."""
    if cfg.mode == "stereo":
        return f"scale: stereo baseline {cfg.baseline} m"
    if cfg.mode == "ms":
        return f"scale: stereo baseline {cfg.baseline} m (MS); temporal poses are learnt at that scale"
    if cfg.mono_scale == "pose_prior":
        return "scale: pose prior (predicted translation rescaled to the known |t| of each frame pair)"
    return f"scale: ground planes only (camera height in [{cfg.h_min}, {cfg.h_max}] m; no pose prior)"


def mixture_parts(logits: torch.Tensor, sigma: torch.Tensor, mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(pi [B,N,H,W] = softmax(logits * mask) * mask, sigma clamped to [0.01, 1])."""
    return torch.softmax(logits * mask, dim=1) * mask, sigma.clamp(SIGMA_MIN, SIGMA_MAX)


def mixture_nll(err: torch.Tensor, weight: torch.Tensor, sig: torch.Tensor) -> torch.Tensor:
    """-log(sum_i weight_i exp(-err_i / s_i) / (2 s_i) + 1e-7) [B,H,W] (the mixture Laplace loss
    of the monocular path) from per-plane errors err and weights (pi, or pi times validity)."""
    lik = (weight / (2.0 * sig) * torch.exp(-err / sig)).sum(dim=1)
    return -torch.log(lik + MLL_EPS)


def reprojection_loss(
    target: torch.Tensor,
    source: torch.Tensor,
    pi: torch.Tensor,
    sig: torch.Tensor,
    xy: torch.Tensor,
    valid: torch.Tensor,
) -> torch.Tensor:
    """Per-pixel mixture Laplace loss [B,H,W] of the reference rebuilt from `source` plane by plane."""
    warped = sample_planes(source, xy)  # [B,N,3,H,W]
    err = (warped - target.unsqueeze(1)).abs().mean(dim=2)
    return mixture_nll(err, valid * pi, sig)


@torch.no_grad()
def identity_loss(target: torch.Tensor, source: torch.Tensor, pi: torch.Tensor, sig: torch.Tensor) -> torch.Tensor:
    """The same mixture scoring the un-warped source (all planes static) [B,H,W]; no gradient."""
    err = (source - target).abs().mean(dim=1, keepdim=True)
    return mixture_nll(err, pi, sig)


def auto_mask(reproj: torch.Tensor, ident: torch.Tensor) -> torch.Tensor:
    """monodepth2 auto-mask [B,H,W]: 1 where min over sources of the reprojection loss is strictly
    below min over sources of the identity loss (reproj, ident [B,S,H,W]); ties (a static copy) -> 0."""
    return (reproj.min(dim=1).values < ident.min(dim=1).values).to(reproj.dtype)


@dataclass
class PoseEstimate:
    """The motion of the original camera from frame t to a source, X_s = R X_t + t."""

    frame_id: int
    r: torch.Tensor  # [B,3,3]
    t: torch.Tensor  # [B,3] metres (after the scale option)


def predict_poses(pose_net: nn.Module, batch: dict[str, torch.Tensor], cfg: Config) -> list[PoseEstimate]:
    """Pose of every temporal source; `mono_scale=pose_prior` (mono mode) rescales |t|."""
    # one batched call for all sources (a DDP module may run only one forward per step);
    # monodepth2 order: the net sees (source, target) for f < 0 and (target, source) for f > 0
    tgt, b = batch["aug_l"], batch["aug_l"].shape[0]
    srcs = [batch["seq_aug_l"][:, j] for j in range(len(FRAME_IDS))]
    first = torch.cat([s if f < 0 else tgt for s, f in zip(srcs, FRAME_IDS)])
    second = torch.cat([tgt if f < 0 else s for s, f in zip(srcs, FRAME_IDS)])
    aa_all, tr_all = pose_net(first, second, batch["grid"].repeat(len(FRAME_IDS), 1, 1, 1))
    out = []
    for j, f in enumerate(FRAME_IDS):
        r, t = pose_from_parameters(aa_all[j * b : (j + 1) * b], tr_all[j * b : (j + 1) * b], invert=f < 0)
        if cfg.mode == "mono" and cfg.mono_scale == "pose_prior":
            prior = batch["t_norm"][:, j]
            if torch.isnan(prior).any():
                raise ValueError("mono_scale=pose_prior but the batch has no pose (t_norm is NaN)")
            t = t * (prior / t.norm(dim=-1).clamp(min=1e-6)).unsqueeze(-1)
        out.append(PoseEstimate(f, r, t))
    return out


def mono_objective(
    model: nn.Module,
    pose_net: nn.Module,
    batch: dict[str, torch.Tensor],
    cfg: Config,
    perceptual: nn.Module | None = None,
    ops: StereoOps | None = None,
) -> StereoOutputs:
    """The `mono` or `ms` training loss; same output type as `stereo_objective` (`ops`: the
    backend of its stereo terms in `ms`)."""
    outs = model(batch["aug_l"], batch["grid"])
    logits, sigma, residual = outs
    b, _, h, w = logits.shape
    d_planes, mask = plane_maps(cfg, residual, batch["grid"], w)
    terms: dict[str, torch.Tensor] = {}
    if cfg.mode == "ms":  # the stereo objective on the same forward pass
        st = stereo_objective(lambda *_: outs, batch, cfg, perceptual, ops=ops)  # type: ignore[arg-type]
        terms.update({f"stereo_{k}" if k == "total" else k: v for k, v in st.terms.items()})
        total, disp, rgb_r = st.total, st.disp, st.rgb_right
    else:
        disp, _ = compose_official(logits, sigma, d_planes, mask)
        terms["smooth"] = smooth_loss(disp, batch["color_l"], cfg.smooth_gamma, cfg.smooth_border)
        total, rgb_r = cfg.lambda_smooth * terms["smooth"], None
    rc = rc_matrix(batch["grid"])
    normals, delta = plane_parameters(cfg, residual, rc, w)
    k = intrinsics(b, h, w, logits)
    pi, sig = mixture_parts(logits, sigma, mask)
    reproj, ident = [], []
    for j, pose in enumerate(predict_poses(pose_net, batch, cfg)):
        r_rect, t_rect = rectify_pose(pose.r, pose.t, rc)
        xy, valid = map_pixels(k, r_rect, t_rect, normals, delta, h, w)
        src = batch["seq_l"][:, j]
        reproj.append(reprojection_loss(batch["color_l"], src, pi, sig, xy, valid))
        ident.append(identity_loss(batch["color_l"], src, pi, sig))
    rep, idl = torch.stack(reproj, dim=1), torch.stack(ident, dim=1)
    am = auto_mask(rep, idl) if cfg.automask else torch.ones_like(rep[:, 0])
    terms["mono_mll"] = (am * rep.min(dim=1).values).mean()
    terms["automask_frac"] = am.mean().detach()
    total = total + cfg.lambda_mono * terms["mono_mll"]
    terms["total"] = total
    return StereoOutputs(total, terms, disp, rgb_r)
