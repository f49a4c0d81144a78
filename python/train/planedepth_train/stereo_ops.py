"""One interface for the stereo terms of the training objective, chosen once from `cfg.kernel`
(and the device) when the objective is built, never inside the loss body.

Implementations (the same numbers; tests/reference/stereo.py is the direct per-plane form):
- `warp_reference.ReferenceOps` (`kernel=reference`): per-plane 2-D grid_sample, as the
  official code has it;
- `warp_fast.NativeRowOps` (`kernel=fused`, CPU with `planedepth_kernels` built): row shifts
  by the compiled kernels;
- `warp_fast.TensorRowOps` (`kernel=fused` elsewhere, e.g. CUDA): row shifts in tensor code,
  through torch.compile when the network is compiled.
"""

from __future__ import annotations

from typing import Protocol

import torch
from torch import Tensor

from .config import Config
from .mixture import PlaneMixture
from .speed import switch_on
from .warp_fast import NativeRowOps, TensorRowOps, native_kernel
from .warp_reference import ReferenceOps


class StereoOps(Protocol):
    """Plane maps, Eq. 4 (composition) and Eq. 7 (mixture likelihood) of one backend."""

    def planes(self, cfg: Config, residual: Tensor, grid: Tensor, width: int) -> tuple[Tensor, Tensor]:
        """(plane disparities, plane masks) in the layout this backend takes."""
        ...

    def terms(
        self, image_l: Tensor, target: Tensor, mix: PlaneMixture, need_lik: bool, need_rgb: bool
    ) -> tuple[Tensor | None, Tensor, Tensor | None]:
        """(likelihood [B,H,W] when `need_lik`, composed disparity [B,1,H,W], composite right
        view [B,3,H,W] when `need_rgb`) of the mixture (raw logits and sigma, this backend's
        plane maps)."""
        ...


def build_stereo_ops(cfg: Config, device: torch.device | str = "cpu") -> StereoOps:
    """The backend of `cfg.kernel` for tensors on `device`."""
    device = torch.device(device)
    if cfg.kernel == "reference":
        return ReferenceOps()
    kernels = native_kernel() if device.type == "cpu" else None
    if kernels is not None:
        return NativeRowOps(kernels)
    cuda = device.type == "cuda"
    return TensorRowOps(compiled=cuda and switch_on(cfg.compile, cuda))
