"""One frame of the label scoring (`bench/distill/labels.py`) as a picture: where each branch fails against
the true occlusion.

Panel (2 x 3 tiles at the GT size): image | true disparity; relative depth error of d | of d_ff
(black = 0, bright = 50 % and more); M_RL^L | M_LR^L in grey. In every tile but the first two,
the true bands are tinted: red = hidden in the right view (left of objects, where d should
fail), blue = hidden from a camera one baseline to the left (right of objects, where d_ff should
fail).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from PIL import Image

from planedepth_train.checkpoint import model_from_checkpoint
from planedepth_train.data import gt_path, image_path, load_depth_png, load_image, read_split, resize_image
from planedepth_train.distill import run_teacher
from planedepth_train.metrics import MAX_DEPTH, MIN_DEPTH
from planedepth_train.predict import metric_depth
from planedepth_train.rectify import full_grid

from .labels import to_gt, true_bands

RED, BLUE = np.array([230.0, 40.0, 40.0]), np.array([40.0, 110.0, 240.0])


def colormap(v: np.ndarray, vmax: float) -> np.ndarray:
    """[H,W] values -> [H,W,3] uint8 with matplotlib's magma, 0..vmax."""
    import matplotlib

    rgb = matplotlib.colormaps["magma"](np.clip(v / max(vmax, 1e-12), 0.0, 1.0))[..., :3]
    return (rgb * 255).astype(np.uint8)


def tint(tile: np.ndarray, hid_r: np.ndarray, hid_m: np.ndarray) -> np.ndarray:
    """Blend the true bands 45 % towards red (hidden right) and blue (hidden mirror)."""
    out = tile.astype(np.float32)
    out[hid_r] = 0.55 * out[hid_r] + 0.45 * RED
    out[hid_m] = 0.55 * out[hid_m] + 0.45 * BLUE
    return out.clip(0, 255).astype(np.uint8)


def panel(
    image: np.ndarray,
    truth: np.ndarray,
    err_d: np.ndarray,
    err_ff: np.ndarray,
    m_rl: np.ndarray,
    m_lr: np.ndarray,
    hid_r: np.ndarray,
    hid_m: np.ndarray,
) -> np.ndarray:
    """The 2 x 3 panel as [3H + 8, 2W + 4, 3] uint8 (all inputs at the GT size [H,W])."""
    grey = [np.repeat((np.clip(m, 0, 1) * 255).astype(np.uint8)[..., None], 3, axis=2) for m in (m_rl, m_lr)]
    tiles = [
        [image, colormap(truth, float(np.percentile(truth, 99)))],
        [tint(colormap(err_d, 0.5), hid_r, hid_m), tint(colormap(err_ff, 0.5), hid_r, hid_m)],
        [tint(grey[0], hid_r, hid_m), tint(grey[1], hid_r, hid_m)],
    ]
    h = image.shape[0]
    vgap, hgap = np.full((4, 2 * image.shape[1] + 4, 3), 255, np.uint8), np.full((h, 4, 3), 255, np.uint8)
    rows = [np.concatenate([a, hgap, b], axis=1) for a, b in tiles]
    return np.concatenate([rows[0], vgap, rows[1], vgap, rows[2]], axis=0)


def save(path: Path, array: np.ndarray, scale: float = 0.5) -> Path:
    """Write the panel, scaled, through a temporary file and a rename."""
    im = Image.fromarray(array)
    im = im.resize((int(im.width * scale), int(im.height * scale)), Image.Resampling.BILINEAR)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp.png")
    im.save(tmp, optimize=True)
    tmp.replace(path)
    return path


@torch.no_grad()
def draw(data: Path, ckpt: Path, split: Path, index: int, path: Path) -> Path:
    """The panel of test frame `index` of a synthetic world, written to `path`."""
    model, cfg, _ = model_from_checkpoint(ckpt)
    lines = read_split(split)
    if not 0 <= index < len(lines):
        raise ValueError(f"frame {index}: {split} has {len(lines)} lines")
    line = lines[index]
    gt = torch.from_numpy(load_depth_png(gt_path(data, line)))
    bands = true_bands(data, gt)
    if bands is None:
        raise ValueError(f"the picture needs a synthetic world with dense depth (no synth_config.json in {data})")
    hid_r, hid_m, truth = bands
    full = load_image(image_path(data, line, line.side))[None]
    t = run_teacher(model, cfg, resize_image(full, cfg.height, cfg.width), full_grid(1, cfg.height, cfg.width))

    def rel_err(disp: torch.Tensor) -> np.ndarray:
        pred = metric_depth(cfg, to_gt(disp, gt))[0, 0].clamp(MIN_DEPTH, MAX_DEPTH)
        return torch.where(gt > 0, (pred - gt).abs() / gt.clamp(min=MIN_DEPTH), torch.zeros_like(gt)).numpy()

    image = (full[0].permute(1, 2, 0).clamp(0, 1).numpy() * 255).astype(np.uint8)
    arr = panel(
        image,
        truth.numpy(),
        rel_err(t.disp),
        rel_err(t.disp_ff),
        to_gt(t.m_rl, gt)[0, 0].numpy(),
        to_gt(t.m_lr, gt)[0, 0].numpy(),
        hid_r.numpy(),
        hid_m.numpy(),
    )
    return save(path, arr)
