"""Stereo self-supervision losses (paper Eq. 7-10; official `trainer.compute_losses`).

total = L_photometric + lambda_1 L_pc + lambda_2 L_ds with
- L_MLL = -log(sum_i pi_i exp(-e_i / s_i) / (2 s_i) + 1e-7), e_i = mean over RGB of |I_i - I_r|;
  `photometric="l1"` replaces it by the composite-image L1 (the paper's baseline);
- L_pc: frozen VGG19 features after pool1, pool2, pool3 (squared error, mean, summed);
- L_ds: edge-aware smoothness of the pixel disparity, gamma = 2, left 20% of columns excluded.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import torch
from torch import nn

from .config import Config
from .mixture import PlaneMixture
from .rectify import full_grid
from .speed import autocast, span
from .stereo_ops import StereoOps, build_stereo_ops

log = logging.getLogger(__name__)

#: Added inside the log of the MLL, as in the official `multimodal_loss`.
MLL_EPS = 1e-7


def l1_loss(rgb: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Composite-image L1 (mean over channels and pixels)."""
    return (rgb - target).abs().mean()


def smooth_loss(disp: torch.Tensor, image: torch.Tensor, gamma: float = 2.0, border: float = 0.2) -> torch.Tensor:
    """Edge-aware smoothness |d_x disp| exp(-gamma mean_c |d_x I|) + same in y, columns >= int(border W)."""
    c0 = int(border * disp.shape[-1])
    disp, image = disp[..., c0:], image[..., c0:]
    gdx = (disp[..., :, :-1] - disp[..., :, 1:]).abs()
    gdy = (disp[..., :-1, :] - disp[..., 1:, :]).abs()
    gix = (image[..., :, :-1] - image[..., :, 1:]).abs().mean(dim=1, keepdim=True)
    giy = (image[..., :-1, :] - image[..., 1:, :]).abs().mean(dim=1, keepdim=True)
    return (gdx * torch.exp(-gamma * gix)).mean() + (gdy * torch.exp(-gamma * giy)).mean()


class VGGPerceptual(nn.Module):
    """Frozen VGG19 (torchvision layout) cut after pool1, pool2 and pool3 (features 0-4, 5-9, 10-18)."""

    mean: torch.Tensor
    std: torch.Tensor

    def __init__(self, weights: str | Path) -> None:
        super().__init__()
        from torchvision.models.vgg import cfgs, make_layers

        path = Path(weights)
        if not path.is_file():
            raise FileNotFoundError(f"VGG19 weights {path} not found")
        from .checkpoint import safe_torch_load

        state = safe_torch_load(path, "VGG19 weights")
        if not isinstance(state, dict):
            raise ValueError(f"{path}: not a torchvision VGG19 state_dict")
        # VGG19 `features` up to pool3; a state_dict holding only these layers is enough
        f = make_layers(cfgs["E"])[:19]
        needed = {f"features.{k}" for k in f.state_dict()}
        missing = sorted(needed - set(state))
        if missing:
            raise ValueError(f"{path}: not a torchvision VGG19 state_dict (missing {missing[:3]})")
        f.load_state_dict({k[len("features.") :]: v for k, v in state.items() if k in needed})
        self.slices = nn.ModuleList([f[0:5], f[5:10], f[10:19]])
        self.register_buffer("mean", torch.tensor([0.485, 0.456, 0.406]).view(1, 3, 1, 1))
        self.register_buffer("std", torch.tensor([0.229, 0.224, 0.225]).view(1, 3, 1, 1))
        for p in self.parameters():
            p.requires_grad_(False)
        self.eval()

    def train(self, mode: bool = True) -> VGGPerceptual:  # always frozen, always eval
        return super().train(False)

    def forward(self, pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        x = (pred - self.mean) / self.std
        with torch.no_grad():
            y = (target - self.mean) / self.std
            ys = []
            for s in self.slices:
                y = s(y)
                ys.append(y)
        loss = pred.new_zeros(())
        for s, yt in zip(self.slices, ys):
            x = s(x)
            loss = loss + ((x - yt) ** 2).mean()
        return loss


def build_perceptual(cfg: Config) -> VGGPerceptual | None:
    """The perceptual loss module, or None (with a message) when no VGG19 weights are given."""
    if not cfg.vgg_weights:
        log.warning("perceptual loss OFF: no VGG19 weights given (vgg_weights=PATH / --vgg-weights)")
        return None
    return VGGPerceptual(cfg.vgg_weights)


def plane_grid(grid: torch.Tensor, cfg: Config) -> torch.Tensor:
    """The grid the predefined planes are built from (paper Sec. 3.3, Eq. ground_planes_rc).

    With `rectify_planes` (default, the paper and official code) it is the crop's grid in the
    original image, so the ground planes stay perpendicular to the road under resize-crop (R_C).
    The "w/o R_C" ablation builds them from the crop's own full grid (horizon at the crop's
    centre row, f_s = 1), as a method unaware of the augmentation would.
    """
    if cfg.rectify_planes:
        return grid
    b, _, h, w = grid.shape
    return full_grid(b, h, w).to(device=grid.device, dtype=grid.dtype)


@dataclass
class StereoOutputs:
    """What one forward pass of the objective produced (for logging and tests)."""

    total: torch.Tensor
    terms: dict[str, torch.Tensor]
    disp: torch.Tensor  # [B,1,H,W] composed left disparity (pixels at W)
    rgb_right: torch.Tensor | None  # [B,3,H,W] composite right view (when a loss needs it)


def stereo_objective(
    model: nn.Module,
    batch: dict[str, torch.Tensor],
    cfg: Config,
    perceptual: nn.Module | None = None,
    mask_r: torch.Tensor | None = None,
    ops: StereoOps | None = None,
) -> StereoOutputs:
    """Forward the network on the (augmented) left image and score the right reconstruction.

    batch: "aug_l" network input, "color_l" / "color_r" non-augmented loss images, "grid".
    mask_r: optional right-view occlusion mask M^R [B,1,H,W] (stage 3, supplement): the MLL map
    is multiplied by it (then averaged over all pixels) and the composite image fed to the
    perceptual / L1 losses becomes M^R·Î_r + (1−M^R)·I_r.
    ops: the stereo terms' backend (`build_stereo_ops`; by default the one of `cfg.kernel` for
    the batch's device).
    """
    if ops is None:
        ops = build_stereo_ops(cfg, batch["aug_l"].device)
    with autocast(cfg.autocast, batch["aug_l"].device):
        heads = model(batch["aug_l"], batch["grid"])
    # the losses in fp32 under bf16 autocast
    logits, sigma, residual = (t.float() if t.dtype in (torch.bfloat16, torch.float16) else t for t in heads)
    target = batch["color_r"]
    need_rgb = perceptual is not None or cfg.photometric == "l1"
    with span("planes"):
        d_planes, mask = ops.planes(cfg, residual, plane_grid(batch["grid"], cfg), batch["aug_l"].shape[-1])
    with span("likelihood"):
        mix = PlaneMixture(logits, sigma, d_planes, mask)
        lik, disp, rgb = ops.terms(batch["color_l"], target, mix, cfg.photometric == "mll", need_rgb)
    if mask_r is not None and rgb is not None:
        rgb = rgb * mask_r + target * (1.0 - mask_r)
    terms: dict[str, torch.Tensor] = {}
    if cfg.photometric == "mll":
        assert lik is not None
        nll = -torch.log(lik + MLL_EPS)
        terms["mll"] = (nll * mask_r[:, 0] if mask_r is not None else nll).mean()
        total = terms["mll"]
    else:
        assert rgb is not None
        terms["l1"] = l1_loss(rgb, target)
        total = terms["l1"]
    if perceptual is not None:
        assert rgb is not None
        terms["pc"] = perceptual(rgb, target)
        total = total + cfg.lambda_pc * terms["pc"]
    with span("smoothness"):
        terms["smooth"] = smooth_loss(disp, batch["color_l"], cfg.smooth_gamma, cfg.smooth_border)
    total = total + cfg.lambda_smooth * terms["smooth"]
    terms["total"] = total
    return StereoOutputs(total, terms, disp, rgb)
