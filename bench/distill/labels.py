"""How good the stage-3 labels are, against the true depth of a synthetic world.

The teacher (`distill.run_teacher`) runs on each test frame and its mirror; the labels "pp",
"unilateral" and "bilateral", plus the teacher's own d and d_ff, are scored with the
`planedepth eval` protocol (`metrics.abs_rel`: disparity bilinearly resized to the GT size,
metric depth from the config's baseline, mean of per-image Abs Rel). Also: Abs Rel on the mask
bands (M_RL^L or M_LR^L < `BAND`, where the masks move the labels), their share of the pixels,
and the share of pixels with each mask < 0.5.

On a synthetic world (dense true depth, synth_config.json) the pixels are also split by the
geometrically TRUE occlusion (`distill.true_occlusion` of the true disparity): "hidden R" (left
pixels the right camera cannot see: where d should fail and M_RL^L should be 0) and "hidden M"
(pixels a camera one baseline to the left cannot see: where d_ff should fail and M_LR^L should
be 0), each split into the bands beside objects and the image border the other camera never sees,
and the rest. The labels rebuilt with the true masks (`ORACLES`) say what perfect masks would give
with this teacher; precision and recall of M < 0.5 against the true bands say how well the masks
find them. `look_offset` measures on which side of a pixel the teacher draws its evidence from.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from planedepth_train.config import Config
from planedepth_train.data import SplitLine, gt_path, image_path, load_depth_png, load_image, resize_image
from planedepth_train.distill import SD_LABELS, TeacherOutputs, pseudo_label, run_teacher, true_occlusion
from planedepth_train.metrics import abs_rel, mean_score
from planedepth_train.mixture import compose_official
from planedepth_train.planes import plane_maps
from planedepth_train.predict import metric_depth
from planedepth_train.rectify import flip_grid, full_grid

#: A pixel is in an occlusion band when M_RL^L or M_LR^L is below this.
BAND = 0.9
#: The true-occlusion regions split into the bands beside objects and the image borders, with
#: their table headings ("hid R": hidden in the right view, d should fail; "hid M": hidden from a
#: camera one baseline to the left, d_ff should fail).
SIDES = {
    "right_objects": "hid R obj",
    "right_border": "hid R bord",
    "mirror_objects": "hid M obj",
    "mirror_border": "hid M bord",
}
#: The labels rebuilt with the geometrically true masks (synthetic world only).
ORACLES = ("unilateral_true_masks", "bilateral_true_masks")
#: Frames (the first ones) on which the receptive-field offset of d and d_ff is measured.
LOOK_FRAMES = 3
NAMES = ("d", "d_ff", *SD_LABELS, *ORACLES)
REGIONS = ("all", "mask_band", "hidden_right", "hidden_mirror", "rest", *SIDES)


def to_gt(x: torch.Tensor, gt: torch.Tensor, mode: str = "bilinear") -> torch.Tensor:
    """[B,C,h,w] resized to the GT size (bilinear, align_corners=False, as the eval protocol; or nearest)."""
    extra = {} if mode == "nearest" else {"align_corners": False}
    return F.interpolate(x, size=gt.shape, mode=mode, **extra)


def label_abs_rel(disp: torch.Tensor, gt: torch.Tensor, cfg: Config, where: torch.Tensor | None = None) -> float | None:
    """Eval-protocol Abs Rel of a [1,1,h,w] network-width disparity against GT [H,W] on `where`."""
    depth = metric_depth(cfg, to_gt(disp.float(), gt))[0, 0].numpy()
    return abs_rel(gt.numpy(), depth, None if where is None else where.numpy())


def true_bands(data: Path, gt: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor] | None:
    """(hidden in the right view, hidden from the mirror camera, true disparity) [H,W] from the
    dense true depth.

    Only for a synthetic world (its synth_config.json gives f and the baseline at the GT size and
    its depth is dense; sky = 0 counts as infinitely far); None on real KITTI (sparse lidar GT).
    """
    conf = data / "synth_config.json"
    if not conf.is_file():
        return None
    c = json.loads(conf.read_text())
    disp = torch.where(gt > 0, c["baseline"] * c["intrinsics"]["f"] / gt.clamp(min=1e-3), torch.zeros_like(gt))
    hid_r, hid_m = true_occlusion(disp.double())
    return hid_r, hid_m, disp


def look_offset(model: torch.nn.Module, cfg: Config, img: torch.Tensor) -> tuple[float, float]:
    """Horizontal receptive-field centroid of the teacher's disparity, minus the pixel (network px).

    For pixels on a coarse grid, the |gradient| of the composed disparity with respect to the
    input image gives where the prediction at x draws its evidence from; its column centroid
    minus x is averaged. Returned for d and for d_ff, both in the ORIGINAL image's coordinates
    (the mirror branch's offset negated). Positive: d at x is driven by content to the right of x,
    so near a depth edge it bleeds the foreground into the band LEFT of objects (the paper's
    occlusion artefact side); negative: into the band right of them.
    """
    h, w = cfg.height, cfg.width
    grid = full_grid(1, h, w)
    cols = torch.arange(w, dtype=img.dtype)
    out = []
    for mirror in (False, True):
        x_in = (img.flip(-1) if mirror else img).clone().requires_grad_(True)
        g = flip_grid(grid) if mirror else grid
        with torch.enable_grad():
            logits, sigma, residual = model(x_in, g)
            d_planes, mask = plane_maps(cfg, residual, g, w)
            disp, _ = compose_official(logits, sigma, d_planes, mask)
            offs = []
            for yy in (h * 5 // 16, h // 2, h * 11 // 16):
                for xx in range(w // 8, w - w // 8 + 1, max(1, w // 16)):
                    (grad,) = torch.autograd.grad(disp[0, 0, yy, xx], x_in, retain_graph=True)
                    a = grad.abs().sum(dim=(0, 1)).sum(dim=0)
                    offs.append(float((a * cols).sum() / a.sum().clamp(min=1e-12)) - xx)
        out.append(float(np.mean(offs)) * (-1.0 if mirror else 1.0))
    return out[0], out[1]


@dataclass
class Tally:
    """Per-frame scores collected over the test frames."""

    acc: dict[str, dict[str, list[float | None]]] = field(
        default_factory=lambda: {k: {r: [] for r in REGIONS} for k in NAMES}
    )
    cover: dict[str, list[float]] = field(default_factory=lambda: {"m_rl": [], "m_lr": [], "m_r": []})
    band: list[float] = field(default_factory=list)
    truth: dict[str, list[float]] = field(default_factory=lambda: {"hidden_right": [], "hidden_mirror": []})
    #: per mask: (|M < .5 & T|, |M < .5|, |T|) per frame, T the true band it should find
    loc: dict[str, list[tuple[float, float, float]]] = field(default_factory=lambda: {"m_rl": [], "m_lr": []})
    looks: list[tuple[float, float]] = field(default_factory=list)


def true_regions(
    t: TeacherOutputs,
    gt: torch.Tensor,
    bands: tuple[torch.Tensor, torch.Tensor, torch.Tensor],
    labels: dict[str, torch.Tensor],
    where: dict[str, torch.Tensor | None],
    tally: Tally,
) -> None:
    """The true-occlusion regions, the true-mask labels and the mask localisation of one frame."""
    hid_r, hid_m, true_disp = bands
    where.update(hidden_right=hid_r, hidden_mirror=hid_m, rest=~(hid_r | hid_m))
    # the image borders the other camera never sees, apart from the bands beside objects
    x = torch.arange(gt.shape[1], dtype=true_disp.dtype)
    border_r, border_m = (x - true_disp) < -0.5, (x + true_disp) > gt.shape[1] - 0.5
    where.update(
        right_objects=hid_r & ~border_r, right_border=border_r, mirror_objects=hid_m & ~border_m, mirror_border=border_m
    )
    tally.truth["hidden_right"].append(float(hid_r.float().mean()))
    tally.truth["hidden_mirror"].append(float(hid_m.float().mean()))
    # the labels with the geometrically true masks, at the GT size (the resize is then a no-op)
    m_rl, m_lr = (~hid_r).double()[None, None], (~hid_m).double()[None, None]
    d, d_ff = to_gt(t.disp, gt).double(), to_gt(t.disp_ff, gt).double()
    labels["unilateral_true_masks"] = pseudo_label("unilateral", d, d_ff, m_rl, m_lr)
    labels["bilateral_true_masks"] = pseudo_label("bilateral", d, d_ff, m_rl, m_lr)
    for k, hid in (("m_rl", hid_r), ("m_lr", hid_m)):
        est = to_gt((getattr(t, k) < 0.5).float(), gt, "nearest")[0, 0] > 0.5
        tally.loc[k].append((float((est & hid).sum()), float(est.sum()), float(hid.sum())))


def score_frame(model: torch.nn.Module, cfg: Config, data: Path, line: SplitLine, tally: Tally) -> None:
    """Every label of one test frame on every region, into `tally`."""
    gt = torch.from_numpy(load_depth_png(gt_path(data, line)))
    img = resize_image(load_image(image_path(data, line, line.side))[None], cfg.height, cfg.width)
    t = run_teacher(model, cfg, img, full_grid(1, cfg.height, cfg.width))
    occ = (t.m_rl < BAND) | (t.m_lr < BAND)  # where the masks move the labels away from pp / d
    occ = to_gt(occ.float(), gt, "nearest")[0, 0] > 0.5
    tally.band.append(float(occ.float().mean()))
    where: dict[str, torch.Tensor | None] = {"all": None, "mask_band": occ}
    labels = {"d": t.disp, "d_ff": t.disp_ff, **{k: t.label(k) for k in SD_LABELS}}
    bands = true_bands(data, gt)
    if bands is not None:
        true_regions(t, gt, bands, labels, where, tally)
    for k, disp in labels.items():
        for r, mask in where.items():
            tally.acc[k][r].append(label_abs_rel(disp, gt, cfg, mask))
    for k in tally.cover:
        tally.cover[k].append(float((getattr(t, k) < 0.5).float().mean()))
    if len(tally.looks) < LOOK_FRAMES:
        tally.looks.append(look_offset(model, cfg, img))


def summary(tally: Tally) -> dict[str, Any]:
    """The JSON-able result of a tally."""
    acc = {k: {r: [v for v in vs if v is not None] for r, vs in regions.items()} for k, regions in tally.acc.items()}
    looks = tally.looks
    res: dict[str, Any] = {
        "abs_rel": {k: mean_score(v["all"]) for k, v in acc.items() if v["all"]},
        "abs_rel_occlusion_band": {k: mean_score(acc[k]["mask_band"]) for k in NAMES if acc[k]["all"]},
        "frames_with_band": len(acc["pp"]["mask_band"]),
        "band_fraction": float(np.mean(tally.band)),
        "mask_fraction_below_half": {k: float(np.mean(v)) for k, v in tally.cover.items()},
        "look_offset_px": {
            "d": float(np.mean([a for a, _ in looks])),
            "d_ff": float(np.mean([b for _, b in looks])),
            "frames": len(looks),
        },
    }
    if tally.truth["hidden_right"]:
        res["abs_rel_by_true_region"] = {k: {r: mean_score(acc[k][r]) for r in REGIONS[2:]} for k in NAMES}
        res["true_band_fraction"] = {k: float(np.mean(v)) for k, v in tally.truth.items()}
        res["mask_localisation"] = {
            k: {
                "precision": sum(a for a, _, _ in v) / max(1.0, sum(b for _, b, _ in v)),
                "recall": sum(a for a, _, _ in v) / max(1.0, sum(c for _, _, c in v)),
                "against": "hidden_right" if k == "m_rl" else "hidden_mirror",
            }
            for k, v in tally.loc.items()
        }
    return res


@torch.no_grad()
def score_labels(model: torch.nn.Module, cfg: Config, data: Path, lines: list[SplitLine]) -> dict[str, Any]:
    """The labels' scores on `lines` of the world `data` (see the module docstring)."""
    tally = Tally()
    for line in lines:
        score_frame(model, cfg, data, line, tally)
    return {"size": [cfg.width, cfg.height], "planes": cfg.n_planes, "frames": len(lines), **summary(tally)}
