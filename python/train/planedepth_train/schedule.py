"""The optimiser and its step schedule: Adam with the official betas and a MultiStepLR over
epochs (official: lr 1e-4, milestones [30, 40] of 50 epochs, gamma 0.5; docs/training.md), and
what a resume with a changed schedule does to a restored one."""

from __future__ import annotations

import logging
from collections import Counter
from typing import Any

import torch

from .config import Config

log = logging.getLogger("planedepth_train")


def setup_optim(model: torch.nn.Module, cfg: Config) -> tuple[torch.optim.Optimizer, Any]:
    """Adam (official betas) and the step schedule. The fused Adam kernel (one pass over all
    parameters; 6x faster than the per-tensor loop on CPU) unless `kernel=reference`."""
    fused = cfg.kernel == "fused" and all(p.dtype in (torch.float32, torch.float64) for p in model.parameters())
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr, betas=(cfg.beta1, cfg.beta2), fused=fused or None)
    sched = torch.optim.lr_scheduler.MultiStepLR(opt, milestones=[int(m) for m in cfg.milestones], gamma=cfg.lr_gamma)
    return opt, sched


def reschedule(opt: torch.optim.Optimizer, sched: Any, cfg: Config, epoch: int) -> None:
    """Puts the config's step schedule on a restored MultiStepLR when it differs from the saved
    one (a resume with new `milestones=`/`lr_gamma=`): later milestones fire as configured, and
    the LR becomes what the new schedule gives at `epoch` (base LR x gamma^(milestones passed)).
    An unchanged schedule is left alone, so an exact resume stays exact."""
    milestones = Counter(int(m) for m in cfg.milestones)
    if milestones == sched.milestones and cfg.lr_gamma == sched.gamma:
        return
    log.warning(
        "resume with a new LR schedule: milestones %s, gamma %s (was %s, %s)",
        sorted(milestones.elements()),
        cfg.lr_gamma,
        sorted(sched.milestones.elements()),
        sched.gamma,
    )
    sched.milestones, sched.gamma = milestones, cfg.lr_gamma
    passed = sum(n for m, n in milestones.items() if m <= epoch)
    for group, base in zip(opt.param_groups, sched.base_lrs, strict=True):
        group["lr"] = base * cfg.lr_gamma**passed
    sched._last_lr = [g["lr"] for g in opt.param_groups]
