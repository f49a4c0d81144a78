"""Stage 3: augmented self-distillation with bilateral occlusion masks (paper Sec. 3.3, Eq.
disp_pp; supplement "Self-distillation Loss"; official `generate_post_process_disp`).

A frozen teacher (the loaded stage-2 model, eval mode) runs on the image and its mirror (mirrored
grid: x negated, W axis reversed). With plane disparities d_i and the warp W(., +-d_i) of
`warp_reference.shift_sample` (x + d samples the left view from the right view, zeros outside):

- M_RL^L (official `o_l`): warp the teacher's left logits to the right view (x + d_i), softmax
  over planes, warp back (x - d_i), sum over planes, clamp <= 1. About 0 where a left pixel is
  hidden in the right view: a band LEFT of every foreground object.
- M_LR^L (`o_fr`): the same on the mirror branch's logits flipped back, shifts swapped (x - d_i,
  then x + d_i): a band RIGHT of every foreground object.
- M^R (`mask_novel`): sum over planes of the teacher's weights warped to the right view, clamp <= 1:
  0 where a right pixel has no source in the left view (right of objects, in the right view).

As in the official code the forward warp of `o_l` uses the left branch's plane disparities and the
backward warp the mirror branch's (and the reverse for `o_fr`); they differ only by the per-image
plane residuals. The logits are the masked ones (ground planes above the horizon get logit 0).

Labels (`sd_label`), with d the teacher's left disparity and d_ff its mirror branch flipped back:
- "pp": d_pp = (d + d_ff) / 2 (plain post-processing, Godard et al.);
- "unilateral" (FAL-Net, Gonzalez Bello & Kim 2020): M_RL^L d + (1 - M_RL^L) d_ff;
- "bilateral" (paper Eq. disp_pp, default): M_RL^L (M_LR^L d_pp + (1 - M_LR^L) d) + (1 - M_RL^L) d_ff.

Stage-3 loss: M^R-masked MLL (map times M^R, mean over all pixels), perceptual loss on
M^R rgb_rec + (1 - M^R) I_r, smoothness, plus lambda_sd |d_hat - d_sd| (mean, pixel disparity).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import torch
from torch import nn

from .config import SD_LABELS, Config, ConfigError
from .losses import StereoOutputs, stereo_objective
from .mixture import compose_official
from .planes import plane_maps
from .rectify import flip_grid
from .speed import span
from .stereo_ops import StereoOps
from .warp_reference import shift_sample

#: Config fields that must agree between teacher and student (same network and plane set).
SHARED_FIELDS = (
    "encoder_layers",
    "use_denseaspp",
    "use_npe",
    "num_ep",
    "dec_channels",
    "plane_residual",
    "n_vertical",
    "d_min",
    "d_max",
    "n_ground",
    "h_min",
    "h_max",
    "baseline",
    "planes",
)


def occlusion_mask(
    logits: torch.Tensor, disp_out: torch.Tensor, disp_back: torch.Tensor, direction: float
) -> torch.Tensor:
    """[B,1,H,W] min(sum_i W(softmax_i(W(l_i, direction d_out_i)), -direction d_back_i), 1).

    direction = +1 gives M_RL^L (left -> right -> left), -1 gives M_LR^L. logits [B,N,H,W] masked.
    """
    fwd = shift_sample(logits.unsqueeze(2), disp_out, direction)[:, :, 0]
    pi = torch.softmax(fwd, dim=1)
    back = shift_sample(pi.unsqueeze(2), disp_back, -direction)[:, :, 0]
    return back.sum(dim=1, keepdim=True).clamp(max=1.0)


def right_view_mask(weights: torch.Tensor, disp: torch.Tensor) -> torch.Tensor:
    """M^R [B,1,H,W] = min(sum_i W(w_i, +d_i), 1): the teacher's weights warped to the right view."""
    return shift_sample(weights.unsqueeze(2), disp, 1.0)[:, :, 0].sum(dim=1, keepdim=True).clamp(max=1.0)


def pseudo_label(
    kind: str, d: torch.Tensor, d_ff: torch.Tensor, m_rl: torch.Tensor, m_lr: torch.Tensor
) -> torch.Tensor:
    """The distillation label `kind` ("pp" | "unilateral" | "bilateral") from d, d_ff and the masks."""
    d_pp = 0.5 * (d + d_ff)
    if kind == "pp":
        return d_pp
    if kind == "unilateral":
        return m_rl * d + (1.0 - m_rl) * d_ff
    if kind == "bilateral":
        return m_rl * (m_lr * d_pp + (1.0 - m_lr) * d) + (1.0 - m_rl) * d_ff
    raise ConfigError(f"sd_label must be one of {SD_LABELS}, got {kind!r}")


def true_occlusion(disp: torch.Tensor, tol: float = 0.5) -> tuple[torch.Tensor, torch.Tensor]:
    """The ideal M_RL^L = 0 and M_LR^L = 0 sets from a dense true disparity [..., H, W] (pixels).

    A left pixel x lands at x - D(x) in the right view. It is hidden there when a pixel to its
    right lands within `tol` px of it or further left (that pixel is nearer: it occludes x), or
    when it lands more than `tol` px left of the first column. The mirror case (a camera one
    baseline to the LEFT, x + D(x)) gives the bands right of objects and the right border.
    Returns (hidden_right, hidden_mirror) as bool tensors; used to score the labels and the
    masks on a synthetic world with dense depth (bench/distill).
    """
    w = disp.shape[-1]
    x = torch.arange(w, dtype=disp.dtype, device=disp.device)
    r = x - disp
    big = torch.full_like(r[..., :1], float("inf"))
    # min over x' > x of r(x'): a reversed cumulative minimum, shifted by one column
    suffix = torch.cat([r.flip(-1).cummin(-1).values.flip(-1)[..., 1:], big], dim=-1)
    hidden_right = (suffix < r + tol) | (r < -tol)
    m = x + disp
    prefix = torch.cat([-big, m.cummax(-1).values[..., :-1]], dim=-1)
    hidden_mirror = (prefix > m - tol) | (m > w - 1 + tol)
    return hidden_right, hidden_mirror


@dataclass
class TeacherOutputs:
    """Everything stage 3 takes from the teacher, all [B,1,H,W] and detached."""

    disp: torch.Tensor  # d: left disparity (pixels at W)
    disp_ff: torch.Tensor  # d_ff: disparity of the mirrored input, flipped back
    m_rl: torch.Tensor  # M_RL^L
    m_lr: torch.Tensor  # M_LR^L
    m_r: torch.Tensor  # M^R (right view)

    def label(self, kind: str) -> torch.Tensor:
        """The pseudo label d_sd of the given kind."""
        return pseudo_label(kind, self.disp, self.disp_ff, self.m_rl, self.m_lr)


def teacher_from_branches(
    logits: torch.Tensor, sigma: torch.Tensor, d_planes: torch.Tensor, mask: torch.Tensor, b: int
) -> TeacherOutputs:
    """TeacherOutputs from a [2B] batch: items :B the image, B: the mirror (mirror coordinates)."""
    disp, w = compose_official(logits, sigma, d_planes, mask)
    ml = logits * mask  # the official decoder's logits are masked
    lf = ml[b:].flip(-1)  # mirror branch, back in left-view coordinates
    dl, df = d_planes[:b], d_planes[b:].flip(-1)
    m_rl = occlusion_mask(ml[:b], dl, df, 1.0)
    m_lr = occlusion_mask(lf, df, dl, -1.0)
    m_r = right_view_mask(w[:b], dl)
    return TeacherOutputs(disp[:b], disp[b:].flip(-1), m_rl, m_lr, m_r)


@torch.no_grad()
def run_teacher(teacher: nn.Module, cfg: Config, image: torch.Tensor, grid: torch.Tensor) -> TeacherOutputs:
    """Teacher forward on [image, mirror(image)] with [grid, flip_grid(grid)]; cfg gives the planes."""
    b, width = image.shape[0], image.shape[-1]
    imgs = torch.cat([image, image.flip(-1)])
    grids = torch.cat([grid, flip_grid(grid)])
    logits, sigma, residual = teacher(imgs, grids)
    d_planes, mask = plane_maps(cfg, residual, grids, width)
    return teacher_from_branches(logits, sigma, d_planes, mask, b)


def freeze(model: nn.Module) -> nn.Module:
    """A frozen eval-mode deep copy (official `fixed_models`)."""
    t = copy.deepcopy(model).eval()
    for p in t.parameters():
        p.requires_grad_(False)
    return t


def load_teacher(cfg: Config, device: torch.device | str = "cpu") -> nn.Module:
    """Load cfg.teacher, check it matches the student's network and planes, return it frozen."""
    from .checkpoint import model_from_checkpoint

    if not cfg.teacher:
        raise ConfigError("stage 3 needs a teacher checkpoint (--teacher CKPT)")
    model, tcfg, _ = model_from_checkpoint(cfg.teacher)
    diff = [f for f in SHARED_FIELDS if getattr(tcfg, f) != getattr(cfg, f)]
    if diff:
        raise ConfigError(f"teacher {cfg.teacher}: config differs from the student in {diff}")
    return freeze(model.to(device))


def stage3_config(cfg: Config) -> Config:
    """Check a stage-3 config; the student starts from the teacher unless init_from is given."""
    if cfg.stage != 3:
        return cfg
    if not cfg.teacher:
        raise ConfigError("stage 3 needs a teacher checkpoint (--teacher CKPT)")
    if getattr(cfg, "mode", "stereo") != "stereo":
        raise ConfigError(f"stage 3 is stereo self-distillation; mode={cfg.mode!r} is not supported")
    if cfg.sd_label not in SD_LABELS:
        raise ConfigError(f"sd_label must be one of {SD_LABELS}, got {cfg.sd_label!r}")
    if not cfg.init_from:
        cfg.init_from = cfg.teacher
    return cfg


def distill_objective(
    model: nn.Module,
    teacher: nn.Module,
    batch: dict[str, torch.Tensor],
    cfg: Config,
    perceptual: nn.Module | None = None,
    ops: StereoOps | None = None,
) -> StereoOutputs:
    """L_distill = L^M_MLL + lambda_pc L^M_pc + lambda_smooth L_ds + lambda_sd L_sd (supplement).

    The teacher sees the student's input ("aug_l", as the official code's color_aug). `ops`: the
    stereo terms' backend (as `stereo_objective`).
    """
    with span("teacher"):
        t = run_teacher(teacher, cfg, batch["aug_l"], batch["grid"])
    out = stereo_objective(model, batch, cfg, perceptual, mask_r=t.m_r, ops=ops)
    terms = out.terms
    terms["sd"] = (out.disp - t.label(cfg.sd_label)).abs().mean()
    total = out.total + cfg.lambda_sd * terms["sd"]
    terms["mask_r"] = t.m_r.mean()
    terms["total"] = total
    return StereoOutputs(total, terms, out.disp, out.rgb_right)


__all__ = [
    "SD_LABELS",
    "TeacherOutputs",
    "occlusion_mask",
    "true_occlusion",
    "right_view_mask",
    "pseudo_label",
    "teacher_from_branches",
    "run_teacher",
    "freeze",
    "load_teacher",
    "stage3_config",
    "distill_objective",
]
