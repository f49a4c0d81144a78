"""One predict-and-score path, the Python twin of `planedepth infer` and `planedepth eval`.

`predict(net, cfg, image)`: the training loader's bicubic resize to the network size, the full
crop grid, the network (a torch module or an ONNX Runtime session of an export), the plane
maps, the official composition, the ground probability (sum of the ground-plane weights), the
confidence (maximum mixture probability) and metric depth ``cfg.baseline * fx_norm * W / disp``
at network width W; every map is bilinearly resized (cv2 INTER_LINEAR semantics) to the
input's size or to `size`. The scores of a prediction are `metrics.py`.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from .config import KITTI_FX_NORM, Config
from .data import resize_image
from .mixture import compose_official, ground_probability, max_mixture_probability
from .planes import plane_maps
from .rectify import full_grid

Heads = tuple[torch.Tensor, torch.Tensor, torch.Tensor]


@dataclass(frozen=True)
class Prediction:
    """One frame's maps [H, W] (float32): disparity in pixels of the map's own width, metric
    depth, ground probability and confidence."""

    disp: np.ndarray
    depth: np.ndarray
    ground: np.ndarray
    confidence: np.ndarray


def is_session(net: Any) -> bool:
    """True for an ONNX Runtime `InferenceSession` (anything with `run` and `get_inputs`)."""
    return not isinstance(net, torch.nn.Module) and hasattr(net, "run") and hasattr(net, "get_inputs")


def session_config(sess: Any) -> Config:
    """The config of an exported model: its ``planedepth.config_json`` with the network size and
    the baseline the export recorded (the size an export runs at may differ from training)."""
    meta = sess.get_modelmeta().custom_metadata_map
    cfg = Config.from_dict(json.loads(meta["planedepth.config_json"]))
    return replace(
        cfg,
        width=int(meta["planedepth.width"]),
        height=int(meta["planedepth.height"]),
        baseline=float(meta.get("planedepth.baseline_m", cfg.baseline)),
    )


def network_heads(net: Any, image: torch.Tensor, grid: torch.Tensor) -> Heads:
    """(logits, sigma, residual) in float32 of a torch module or an ONNX Runtime session."""
    if is_session(net):
        feeds = {"image": image.numpy(), "grid": grid.numpy()}
        outs = net.run(["logits", "sigma", "residual"], feeds)
        return tuple(torch.from_numpy(a) for a in outs)  # type: ignore[return-value]
    logits, sigma, residual = net(image, grid)
    return logits.float(), sigma.float(), residual.float()


def _resize(x: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """[B,1,h,w] bilinearly resized (align_corners=False: cv2 INTER_LINEAR) to `size`."""
    if tuple(x.shape[-2:]) == tuple(size):
        return x
    return F.interpolate(x, size=size, mode="bilinear", align_corners=False)


def _np(t: torch.Tensor) -> list[np.ndarray]:
    """[B,1,H,W] -> B float32 arrays [H,W]."""
    return list(t[:, 0].detach().float().cpu().numpy())


def composed_disparity(cfg: Config, heads: Heads, grid: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(disparity [B,1,h,w] in pixels at the network width, plane weights [B,N,h,w])."""
    logits, sigma, residual = heads
    d_planes, mask = plane_maps(cfg, residual, grid, cfg.width)
    return compose_official(logits, sigma, d_planes, mask)


def metric_depth(cfg: Config, disp: torch.Tensor) -> torch.Tensor:
    """Depth in metres of a network-width pixel disparity (any size): B fx_norm W / disp."""
    return cfg.baseline * KITTI_FX_NORM * cfg.width / disp


def depth_maps(cfg: Config, heads: Heads, grid: torch.Tensor, size: tuple[int, int]) -> list[np.ndarray]:
    """Only the depth of each batch item at `size` (what `planedepth infer --outputs depth-npy`
    computes; the timing baselines use it)."""
    disp, _ = composed_disparity(cfg, heads, grid)
    return _np(metric_depth(cfg, _resize(disp, size)))


def compose(cfg: Config, heads: Heads, grid: torch.Tensor, size: tuple[int, int]) -> list[Prediction]:
    """Every map of each batch item from the network's heads, resized to `size` (h, w)."""
    disp, weights = composed_disparity(cfg, heads, grid)
    disp = _resize(disp, size)
    maps = zip(
        _np(disp * (size[1] / cfg.width)),
        _np(metric_depth(cfg, disp)),
        _np(_resize(ground_probability(weights, cfg.n_vertical), size)),
        _np(_resize(max_mixture_probability(weights), size)),
    )
    return [Prediction(*m) for m in maps]


@torch.no_grad()
def predict_batch(net: Any, cfg: Config, images: torch.Tensor, size: tuple[int, int] | None = None) -> list[Prediction]:
    """Predictions for images [B,3,h,w] in [0,1] (one size), at size (h, w) or the input's."""
    out_size = size or (int(images.shape[-2]), int(images.shape[-1]))
    x = resize_image(images, cfg.height, cfg.width)
    grid = full_grid(images.shape[0], cfg.height, cfg.width)
    device = next(net.parameters(), torch.empty(0)).device if isinstance(net, torch.nn.Module) else torch.device("cpu")
    heads = network_heads(net, x.to(device), grid.to(device))
    return compose(cfg, tuple(h.cpu() for h in heads), grid, out_size)  # type: ignore[arg-type]


def predict(net: Any, cfg: Config, image: torch.Tensor, size: tuple[int, int] | None = None) -> Prediction:
    """The prediction for one image [3,h,w] in [0,1], at size (h, w) or the input's."""
    return predict_batch(net, cfg, image[None], size)[0]
