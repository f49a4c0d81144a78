"""The supervised ceiling of bench/learn (`supervision=depth`, docs/results.md "Controls").

The same network and output parameterisation as the self-supervised method (planes, residuals,
the official mixture composition of `mixture.compose_official`: the depth `planedepth infer`
exports), trained on the world's dense ground truth instead of the stereo photometric loss:

    L = mean over valid pixels of |log Z_composed - log Z_true|

An L1 on log depth rather than the MLL with the true disparity as its target: the MLL scores
the mixture density at the truth, which a model can raise with a sharp component near the truth
while the composition (the product's output, w_i ~ pi_i / sigma_i over all planes) is elsewhere;
the log-depth L1 scores exactly the depth that is evaluated, and equally at every distance (Abs
Rel is relative). There is no smoothness term (the truth is dense). Pixels without GT (sky, or
beyond 1e-3..80 m, the eval range) are left out.

The ground truth follows the training item: the dataset draws the same l/r swap as
`StereoDataset`, mirrors the GT with the images, and samples it at the item's crop grid
(nearest: no mixing of depths across object edges).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from .config import Config
from .data import OTHER, SplitLine, StereoDataset, append_mirrored, gt_path, load_depth_png
from .losses import StereoOutputs, plane_grid
from .metrics import MAX_DEPTH, MIN_DEPTH
from .mixture import compose_official, disp_to_depth
from .planes import plane_rows
from .rectify import crop_scale
from .speed import autocast


def sample_at_grid(depth: torch.Tensor, grid: torch.Tensor) -> torch.Tensor:
    """[1,h,w] depth of the full frame [1,H0,W0] at the item's grid [2,h,w] (normalised
    original-frame coordinates, align_corners=True), nearest neighbour."""
    g = grid.permute(1, 2, 0)[None].to(depth.dtype)
    return F.grid_sample(depth[None], g, mode="nearest", padding_mode="zeros", align_corners=True)[0]


class DepthDataset(StereoDataset):
    """`StereoDataset` items plus "depth_l" / "depth_r" [1,h,w] (metres, 0 = no GT): the dense GT
    of the cameras that became the item's left and right views, mirrored with them."""

    def __init__(self, root: str | Path, split: str | Path, cfg: Config, augment: bool = True) -> None:
        super().__init__(root, split, cfg, augment)
        from .data import DataError

        for line in self.lines:  # fail before training starts, naming the first missing GT
            for side in ("l", "r"):
                p = gt_path(self.root, SplitLine(line.folder, line.frame, side))
                if not p.is_file():
                    raise DataError(f"supervision=depth needs dense GT: {p} not found")

    def views(self, line: SplitLine, seed: int) -> tuple[str, bool]:
        """(camera side of the item's left view, whether it is mirrored): the first draw of
        `StereoDataset.__getitem__` is its l/r swap-and-mirror decision."""
        g = torch.Generator().manual_seed(int(seed))
        swap = self.augment and self.cfg.lr_flip and torch.rand(1, generator=g).item() < 0.5
        return (OTHER[line.side] if swap else line.side), (line.side == "r") != swap

    def __getitem__(self, key: Any) -> dict[str, torch.Tensor]:
        item = super().__getitem__(key)
        i, seed = key if isinstance(key, tuple) else (key, key)
        line = self.lines[i]
        cam, mirrored = self.views(line, seed)
        for name, side in (("depth_l", cam), ("depth_r", OTHER[cam])):
            full = load_depth_png(gt_path(self.root, SplitLine(line.folder, line.frame, side)))
            full = np.ascontiguousarray(full[:, ::-1]) if mirrored else full
            item[name] = sample_at_grid(torch.from_numpy(full)[None], item["grid"])
        return item


def append_mirrored_depth(batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """`append_mirrored` with the GT: the mirrored pair's left view is the mirrored right view."""
    out = append_mirrored(batch)
    out["depth_l"] = torch.cat([batch["depth_l"], batch["depth_r"].flip(-1)])
    out["depth_r"] = torch.cat([batch["depth_r"], batch["depth_l"].flip(-1)])
    return out


def log_depth_l1(pred: torch.Tensor, gt: torch.Tensor) -> torch.Tensor:
    """Mean |log pred - log gt| over pixels with MIN_DEPTH < gt < MAX_DEPTH (0 if there are none)."""
    valid = (gt > MIN_DEPTH) & (gt < MAX_DEPTH)
    if not bool(valid.any()):
        return pred.sum() * 0.0
    return (torch.log(pred.clamp(min=MIN_DEPTH)[valid]) - torch.log(gt[valid])).abs().mean()


def composed_depth(
    heads: tuple[torch.Tensor, torch.Tensor, torch.Tensor], grid: torch.Tensor, cfg: Config
) -> tuple[torch.Tensor, torch.Tensor]:
    """(metric depth [B,1,H,W], pixel disparity [B,1,H,W]) of the official composition."""
    logits, sigma, residual = heads
    width = logits.shape[-1]
    d_rows, mask = plane_rows(cfg, residual, plane_grid(grid, cfg), width)
    disp, _ = compose_official(logits, sigma, d_rows, mask)
    return disp_to_depth(disp, width, crop_scale(grid), cfg.baseline), disp


def depth_objective(model: nn.Module, batch: dict[str, torch.Tensor], cfg: Config) -> StereoOutputs:
    """The supervised loss of one (mirrored-half appended) batch."""
    with autocast(cfg.autocast, batch["aug_l"].device):
        heads = model(batch["aug_l"], batch["grid"])
    logits, sigma, residual = (t.float() for t in heads)
    depth, disp = composed_depth((logits, sigma, residual), batch["grid"], cfg)
    loss = log_depth_l1(depth, batch["depth_l"])
    return StereoOutputs(loss, {"total": loss}, disp, None)  # log.csv's `total` is the log-depth L1
