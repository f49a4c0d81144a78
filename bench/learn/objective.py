"""Control 2: does the training objective prefer the truth? (docs/results.md, "Controls")

  python -m bench.learn.objective --world /tmp/learn31/world_s1 --ckpt RUN/last.ckpt \
      --json bench/out/learn_objective.json --picture docs/img/learn/objective_0.png

The stage-1 loss as trained (the mixture-Laplace MLL of the right view through the planes, plus
lambda_smooth times the edge-aware smoothness of the left disparity; the fast training kernels of
`stereo_ops`) on the test frames at the network size, for the trained model's outputs and for
outputs that encode the true depth (`truth.py`: logits on the nearest plane, residuals fitted,
sigma 0.01), pooled per region:

- MLL regions are those of the RIGHT view (where the MLL lives): road (incl. markings),
  sidewalk + terrain, objects (everything else with depth), sky, and occluded (right pixels whose
  true correspondence in the left view is outside it or hidden: no plane can explain them);
- the smoothness regions are those of the left view (no occlusion there).

Three more truths: the true logits with each pixel's best sigma (its own photometric error at the
true disparity), with the MODEL's sigma (does sharpness cost?), and the truth
with sidewalk and terrain on vertical planes (the ground-recall question: does the loss prefer
them on the ground planes?). A lower number is preferred by the objective.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch
from PIL import Image

from planedepth_train.checkpoint import model_from_checkpoint
from planedepth_train.config import Config
from planedepth_train.data import (
    SIDES,
    SplitLine,
    gt_path,
    image_path,
    load_depth_png,
    load_image,
    read_split,
    resize_image,
)
from planedepth_train.losses import MLL_EPS
from planedepth_train.mixture import SIGMA_MAX, SIGMA_MIN, PlaneMixture
from planedepth_train.rectify import full_grid
from planedepth_train.stereo_ops import build_stereo_ops
from planedepth_train.supervised import sample_at_grid
from planedepth_train.warp_reference import shift_sample

from .truth import true_disparity, truth_heads

REGIONS = ("road", "sidewalk+terrain", "objects", "sky", "occluded")
CANDIDATES = ("model", "truth", "truth_best_sigma", "truth_model_sigma", "truth_side_vertical")
Heads = tuple[torch.Tensor, torch.Tensor, torch.Tensor]


def region_map(cls: np.ndarray) -> np.ndarray:
    """[H,W] region index of class ids (synth/scene.py): 0 road, 1 sidewalk+terrain, 2 objects, 3 sky."""
    out = np.full(cls.shape, 2, np.int64)
    out[np.isin(cls, (1, 2))] = 0
    out[np.isin(cls, (3, 5))] = 1
    out[cls == 0] = 3
    return out


def occluded(depth_l: torch.Tensor, depth_r: torch.Tensor, cfg: Config, tol: float = 0.05) -> torch.Tensor:
    """[H,W] right pixels with no valid correspondence x + d in the left view (out of view, or the
    left pixel there is at another depth: hidden); sky is never occluded."""
    h, w = depth_r.shape
    d = true_disparity(depth_r, cfg, w)
    x = torch.arange(w).view(1, w) + d
    xi = x.round().long()
    out_of_view = (xi < 0) | (xi >= w)
    zl = depth_l.gather(1, xi.clamp(0, w - 1))
    hidden = (zl - depth_r).abs() > tol * depth_r
    return (depth_r > 0) & (out_of_view | hidden)


def smooth_map(disp: torch.Tensor, image: torch.Tensor, cfg: Config) -> torch.Tensor:
    """[H,W] per-pixel edge-aware smoothness (losses.smooth_loss's terms, x and y, zero in the
    excluded left border and in the last column / row)."""
    gdx = (disp[..., :, :-1] - disp[..., :, 1:]).abs()
    gdy = (disp[..., :-1, :] - disp[..., 1:, :]).abs()
    gix = (image[..., :, :-1] - image[..., :, 1:]).abs().mean(dim=1, keepdim=True)
    giy = (image[..., :-1, :] - image[..., 1:, :]).abs().mean(dim=1, keepdim=True)
    m = torch.zeros_like(disp[0, 0])
    m[:, :-1] += (gdx * torch.exp(-cfg.smooth_gamma * gix))[0, 0]
    m[:-1, :] += (gdy * torch.exp(-cfg.smooth_gamma * giy))[0, 0]
    m[:, : int(cfg.smooth_border * disp.shape[-1])] = 0.0
    return m


def loss_maps(cfg: Config, left: torch.Tensor, right: torch.Tensor, grid: torch.Tensor, heads: Heads) -> tuple:
    """(MLL [H,W] on the right view, smoothness [H,W] on the left view, composed disparity [H,W])."""
    ops = build_stereo_ops(cfg, "cpu")
    logits, sigma, residual = heads
    d_planes, mask = ops.planes(cfg, residual, grid, left.shape[-1])
    lik, disp, _ = ops.terms(left, right, PlaneMixture(logits, sigma, d_planes, mask), True, False)
    assert lik is not None
    return -torch.log(lik + MLL_EPS)[0], smooth_map(disp, left, cfg), disp[0, 0]


def frame_inputs(world: Path, line: SplitLine, cfg: Config) -> dict:
    """Images, GT depths and class ids of both cameras at the network size."""
    h, w = cfg.height, cfg.width
    grid = full_grid(1, h, w)
    out: dict = {"grid": grid}
    for side in ("l", "r"):
        img = resize_image(load_image(image_path(world, line, side))[None], h, w)
        dep = load_depth_png(gt_path(world, SplitLine(line.folder, line.frame, side)))
        cls_png = world / line.folder / "class_id" / SIDES[side] / f"{line.frame:010d}.png"
        cls = np.asarray(Image.open(cls_png), dtype=np.float32)
        out[f"img_{side}"] = img
        out[f"depth_{side}"] = sample_at_grid(torch.from_numpy(dep)[None], grid[0])[0]
        out[f"cls_{side}"] = sample_at_grid(torch.from_numpy(cls)[None], grid[0])[0].numpy().astype(np.int64)
    return out


def best_sigma(cfg: Config, f: dict) -> torch.Tensor:
    """[1,1,H,W] sigma of each left pixel that minimises its own Laplace term e/s + log 2s
    (s = e, clamped to the head's range), e = its photometric error at the true disparity."""
    d = true_disparity(f["depth_l"], cfg, cfg.width)[None, None]
    seen = shift_sample(f["img_r"][:, None], d, -1.0)[:, 0]  # the right view at x - d
    e = (seen - f["img_l"]).abs().mean(dim=1, keepdim=True)
    return e.clamp(SIGMA_MIN, SIGMA_MAX)


def candidates(cfg: Config, f: dict, model_heads: Heads) -> dict[str, Heads]:
    """The model's heads and the three truths of one frame."""
    ground = torch.from_numpy(region_map(f["cls_l"]) <= 1)
    road = torch.from_numpy(region_map(f["cls_l"]) == 0)
    truth = truth_heads(cfg, f["depth_l"], ground, f["grid"])
    side_vertical = truth_heads(cfg, f["depth_l"], road, f["grid"])
    return {
        "model": model_heads,
        "truth": truth,
        "truth_best_sigma": (truth[0], best_sigma(cfg, f).expand_as(truth[1]), truth[2]),
        "truth_model_sigma": (truth[0], model_heads[1], truth[2]),
        "truth_side_vertical": side_vertical,
    }


def evaluate(world: Path, ckpt: Path, every: int, picture: Path | None, pick: int) -> dict:
    model, cfg, meta = model_from_checkpoint(ckpt)
    lines = read_split(world / "splits" / "test_files.txt")[::every]
    sums = {c: {r: [0.0, 0.0] for r in (*REGIONS, "all")} for c in CANDIDATES}  # MLL sum, smooth sum
    counts = {r: [0, 0] for r in (*REGIONS, "all")}  # right pixels, left pixels
    truth_abs_rel = []
    for n, line in enumerate(lines):
        f = frame_inputs(world, line, cfg)
        with torch.no_grad():
            mh = tuple(t.float() for t in model(f["img_l"], f["grid"]))
            reg_r = region_map(f["cls_r"])
            reg_r[occluded(f["depth_l"], f["depth_r"], cfg).numpy()] = 4
            reg_l = region_map(f["cls_l"])
            maps = {
                c: loss_maps(cfg, f["img_l"], f["img_r"], f["grid"], hd) for c, hd in candidates(cfg, f, mh).items()
            }
        for r_i, r in enumerate((*REGIONS, "all")):
            sel_r = reg_r == r_i if r != "all" else np.ones_like(reg_r, bool)
            sel_l = reg_l == r_i if r != "all" else np.ones_like(reg_l, bool)
            counts[r][0] += int(sel_r.sum())
            counts[r][1] += int(sel_l.sum())
            for c, (mll, sm, _) in maps.items():
                sums[c][r][0] += float(mll.numpy()[sel_r].sum())
                sums[c][r][1] += float(sm.numpy()[sel_l].sum())
        valid = f["depth_l"] > 0
        z = cfg.baseline * 0.58 * cfg.width / maps["truth"][2].clamp(min=1e-6)
        truth_abs_rel.append(float(((z - f["depth_l"]).abs() / f["depth_l"].clamp(min=1e-3))[valid].mean()))
        if picture is not None and n == pick:
            from .objective_picture import write_picture

            write_picture(picture, f, maps, reg_r)
    table = {
        c: {
            r: {
                "mll": sums[c][r][0] / max(1, counts[r][0]),
                "smooth": sums[c][r][1] / max(1, counts[r][1]),
            }
            for r in (*REGIONS, "all")
        }
        for c in CANDIDATES
    }
    for c in CANDIDATES:
        t = table[c]["all"]
        t["objective"] = t["mll"] + cfg.lambda_smooth * t["smooth"]
    share = {r: counts[r][0] / max(1, counts["all"][0]) for r in REGIONS}
    return {
        "checkpoint": str(ckpt),
        "step": meta.get("step"),
        "world": str(world),
        "frames": len(lines),
        "lambda_smooth": cfg.lambda_smooth,
        "right_pixel_share": share,
        "truth_abs_rel": float(np.mean(truth_abs_rel)),
        "table": table,
    }


def report(res: dict) -> str:
    """Markdown table: per region, the MLL (and smoothness) of each candidate."""
    head = "| region | share of right pixels | " + " | ".join(f"MLL {c}" for c in CANDIDATES) + " |"
    rows = [head, "|" + "---|" * (2 + len(CANDIDATES))]
    for r in (*REGIONS, "all"):
        share = res["right_pixel_share"].get(r, 1.0)
        vals = " | ".join(f"{res['table'][c][r]['mll']:.3f}" for c in CANDIDATES)
        rows.append(f"| {r} | {share:.3f} | {vals} |")
    vals = " | ".join(f"{res['table'][c]['all']['smooth']:.4f}" for c in CANDIDATES)
    rows.append(f"| smoothness (left view, all) | | {vals} |")
    vals = " | ".join(f"{res['table'][c]['all']['objective']:.3f}" for c in CANDIDATES)
    rows.append(f"| **objective** (MLL + {res['lambda_smooth']} smooth) | | {vals} |")
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--world", type=Path, required=True, help="synthetic world (its test split is used)")
    p.add_argument("--ckpt", type=Path, required=True, help="trained torch checkpoint (last.ckpt)")
    p.add_argument("--every", type=int, default=2, help="every k-th test-split line (bench/learn: 2)")
    p.add_argument("--json", type=Path, default=None)
    p.add_argument("--picture", type=Path, default=None, help="PNG of one frame's loss maps")
    p.add_argument("--pick", type=int, default=0, help="which frame (index among the used lines)")
    a = p.parse_args(argv)
    for path, what in ((a.world / "splits" / "test_files.txt", "test split"), (a.ckpt, "checkpoint")):
        if not path.is_file():
            print(f"error: {what} {path} not found", file=sys.stderr)
            return 2
    torch.set_num_threads(1)
    res = evaluate(a.world, a.ckpt, a.every, a.picture, a.pick)
    md = report(res)
    print(f"{a.ckpt} (step {res['step']}), {res['frames']} frames; truth's own Abs Rel {res['truth_abs_rel']:.3f}")
    print(md)
    if a.json is not None:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        tmp = a.json.with_suffix(".json.tmp")
        tmp.write_text(json.dumps({**res, "markdown": md}, indent=1) + "\n")
        tmp.replace(a.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
