"""Where a bench/learn model's depth error is: ground vs other pixels, and by true depth.

  .venv/bin/python -m bench.learn.diagnose --world /tmp/learn/world --ckpt RUN/last.ckpt [--every 6]

Protocol as `planedepth eval` (disparity bilinearly resized to the GT size, Garg crop,
1e-3 < gt < 80, prediction clamped to [1e-3, 80]) on the world's dense GT of the test split.
Also the Abs Rel of a per-row oracle (each row predicts the median of its own true depths), a
yardstick for what row position alone can give. Prints a table and writes JSON (--json).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np
import torch
from PIL import Image

from planedepth_train.checkpoint import model_from_checkpoint
from planedepth_train.data import SIDES, gt_path, image_path, load_depth_png, load_image, read_split
from planedepth_train.metrics import MAX_DEPTH, MIN_DEPTH, abs_rel, valid_mask
from planedepth_train.predict import predict

BINS = [0.0, 5.0, 10.0, 20.0, 40.0, 80.0]


def depth_bins(pp: np.ndarray, pg: np.ndarray) -> list[dict]:
    """Share, Abs Rel and median pred/true of the pooled non-ground pixels in each `BINS` range."""
    bins = []
    for lo, hi in zip(BINS[:-1], BINS[1:]):
        s = (pg >= lo) & (pg < hi)
        if s.any():
            bins.append(
                {
                    "gt_m": [lo, hi],
                    "share": float(s.mean()),
                    "abs_rel": float(np.mean(np.abs(pp[s] - pg[s]) / pg[s])),
                    "median_pred_over_gt": float(np.median(pp[s] / pg[s])),
                }
            )
    return bins


def score_frames(a: argparse.Namespace, model: Any, cfg: Any) -> tuple[dict[str, list], np.ndarray, np.ndarray]:
    """Per-frame Abs Rel (all, ground, other pixels, the row-median oracle) and the pooled
    non-ground (prediction, truth) pixels."""
    per: dict[str, list] = {"all": [], "ground": [], "other": [], "row_oracle": []}
    pooled_pred, pooled_gt = [], []
    for line in read_split(a.world / "splits" / "test_files.txt")[:: a.every]:
        gt = load_depth_png(gt_path(a.world, line))
        h, w = gt.shape
        depth = predict(model, cfg, load_image(image_path(a.world, line, line.side)), (h, w)).depth
        pred = np.clip(depth, MIN_DEPTH, MAX_DEPTH)
        cam = SIDES[line.side]
        ground = np.asarray(Image.open(a.world / line.folder / "ground_mask" / cam / f"{line.frame:010d}.png")) > 0
        valid = valid_mask(gt)
        for k, where in (("all", None), ("ground", ground), ("other", ~ground)):
            v = abs_rel(gt, depth, where)
            per[k].append(np.nan if v is None else v)
        oracle = np.full_like(gt, MIN_DEPTH)
        for r in range(h):
            if valid[r].any():
                oracle[r] = np.median(gt[r][valid[r]])
        per["row_oracle"].append(abs_rel(gt, oracle))
        pooled_pred.append(pred[valid & ~ground])
        pooled_gt.append(gt[valid & ~ground])
    return per, np.concatenate(pooled_pred), np.concatenate(pooled_gt)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--world", type=Path, required=True)
    p.add_argument("--ckpt", type=Path, required=True)
    p.add_argument("--every", type=int, default=6, help="every k-th test-split line")
    p.add_argument("--json", type=Path, default=None)
    a = p.parse_args(argv)
    torch.set_num_threads(1)
    model, cfg, meta = model_from_checkpoint(a.ckpt)
    per, pp, pg = score_frames(a, model, cfg)
    bins = depth_bins(pp, pg)
    res = {
        "checkpoint": str(a.ckpt),
        "step": meta.get("step"),
        "frames": len(per["all"]),
        "abs_rel": {k: float(np.nanmean(v)) for k, v in per.items()},
        "other_by_true_depth": bins,
    }
    print(f"{a.ckpt} (step {res['step']}), {res['frames']} test frames")
    for k, v in res["abs_rel"].items():
        print(f"  Abs Rel {k:<11} {v:.3f}")
    print("  non-ground pixels by true depth:")
    for b in bins:
        print(
            f"    {b['gt_m'][0]:>4.0f}-{b['gt_m'][1]:<3.0f} m  share {b['share']:.2f}  Abs Rel {b['abs_rel']:.3f}"
            f"  median pred/true {b['median_pred_over_gt']:.2f}"
        )
    if a.json is not None:
        a.json.write_text(json.dumps(res, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
