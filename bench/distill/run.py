"""bench/distill: accuracy of the three self-distillation labels (paper Table "distillation label").

On a synthetic KITTI-layout world (dense true depth; 3 drives x 40 frames at 640x192, one test
drive) and a briefly trained tiny stage-1 -> stage-2 model (32 planes, 192x64), the teacher (`planedepth_train.distill.run_teacher`) runs on every test frame and its
mirror; the labels "pp" (plain post-processing), "unilateral" (FAL-Net mask) and "bilateral"
(paper Eq. disp_pp), plus the teacher's own d and d_ff, are scored against the true depth with
the eval protocol (disparity bilinearly resized to the GT size, metric depth B f_x W / d,
1e-3 < gt < 80, Garg crop, prediction clamped to [1e-3, 80], mean of per-image Abs Rel).
Also: Abs Rel on the occlusion bands (M_RL^L or M_LR^L < 0.9, where the masks move the labels),
their share of the pixels (GT size, before the crop), and the share of pixels with each mask < 0.5.

  # everything (synth world, a few minutes of niced CPU training, scoring):
  .venv/bin/python bench/distill/run.py --work /tmp/sd_bench
  # score an existing world and checkpoint only:
  .venv/bin/python bench/distill/run.py --data DIR --ckpt RUN/last.ckpt

Prints a table and writes bench/out/distill.json (or --json PATH).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

REPO = Path(__file__).resolve().parents[2]
OUT = REPO / "bench" / "out" / "distill.json"
#: A pixel is in an occlusion band when M_RL^L or M_LR^L is below this.
BAND = 0.9
GARG = (0.40810811, 0.99189189, 0.03594771, 0.96405229)
#: The small plane set and sizes of the bench model (shared 2-core CPU, <= 10 min of training):
#: stage 1 with the resize-crop at 192x64, then a stage-2 style no-crop full-frame finetune kept at
#: 192x64 (the 2x stage-2 size costs 4x per step), which is also the size the labels are built at.
PLANES = ["n_vertical=25", "n_ground=7"]
S1 = ["--steps", "125", "width=192", "height=64", "ckpt_every=25", "log_every=10", "lr=3e-4"]
S2 = ["--steps", "25", "width=192", "height=64", "ckpt_every=5", "log_every=5", "lr=7.5e-5"]


def sh(cmd: list[str]) -> float:
    t = time.time()
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    subprocess.run(["nice", "-n", "10", *cmd], check=True, env=env, cwd=REPO)
    return time.time() - t


def prepare(work: Path, seed: int) -> tuple[Path, Path, dict[str, float]]:
    """Synthetic world + stage 1 + stage 2 (tiny); returns (data root, stage-2 ckpt, wall times)."""
    py, data = sys.executable, work / "world"
    times = {"synth_s": sh([py, "-m", "planedepth_train.synth", "--out", str(data), "--drives", "3", "--frames", "40",
                            "--seed", str(seed), "--width", "640", "--height", "192", "--lidar", "none"])}
    base = [py, "-m", "planedepth_train.train", "--config", "tiny", "--data-root", str(data),
            "--train-split", str(data / "splits" / "train_files.txt")]
    times["stage1_s"] = sh([*base, "--out", str(work / "s1"), *S1, *PLANES])
    times["stage2_s"] = sh([*base, "--stage", "2", "--init-from", str(work / "s1" / "last.ckpt"),
                            "--out", str(work / "s2"), *S2, *PLANES])
    return data, work / "s2" / "last.ckpt", times


def abs_rel(disp: torch.Tensor, gt: torch.Tensor, width: int, baseline: float, where: torch.Tensor | None = None
            ) -> float | None:
    """Eval-protocol Abs Rel of a [1,1,h,w] disparity against GT [H,W]; `where` [H,W] restricts it."""
    from planedepth_train.mixture import disp_to_depth

    d = F.interpolate(disp, size=gt.shape, mode="bilinear", align_corners=False)
    pred = disp_to_depth(d, width, 1.0, baseline)[0, 0]
    h, w = gt.shape
    crop = torch.zeros_like(gt, dtype=torch.bool)
    crop[int(GARG[0] * h) : int(GARG[1] * h), int(GARG[2] * w) : int(GARG[3] * w)] = True
    valid = (gt > 1e-3) & (gt < 80) & crop
    if where is not None:
        valid &= where
    if valid.sum() == 0:
        return None
    p, t = pred[valid].clamp(1e-3, 80), gt[valid]
    return float(((p - t).abs() / t).mean())


@torch.no_grad()
def score(data: Path, ckpt: Path, split: Path, max_frames: int) -> dict:
    from planedepth_train.checkpoint import model_from_checkpoint
    from planedepth_train.data import gt_path, image_path, load_depth_png, load_image, read_split, resize_image
    from planedepth_train.distill import SD_LABELS, run_teacher
    from planedepth_train.rectify import full_grid

    model, cfg, meta = model_from_checkpoint(ckpt)
    names = ["d", "d_ff", *SD_LABELS]
    full: dict[str, list[float]] = {k: [] for k in names}
    band: dict[str, list[float]] = {k: [] for k in names}
    cover: dict[str, list[float]] = {"m_rl": [], "m_lr": [], "m_r": []}
    differ: list[float] = []
    lines = read_split(split)[:max_frames]
    for line in lines:
        gt = torch.from_numpy(load_depth_png(gt_path(data, line)))
        img = resize_image(load_image(image_path(data, line, line.side))[None], cfg.height, cfg.width)
        t = run_teacher(model, cfg, img, full_grid(1, cfg.height, cfg.width))
        occ = (t.m_rl < BAND) | (t.m_lr < BAND)  # where the masks move the labels away from pp / d
        occ = F.interpolate(occ.float(), size=gt.shape, mode="nearest")[0, 0] > 0.5
        differ.append(float(occ.float().mean()))
        for k in names:
            disp = {"d": t.disp, "d_ff": t.disp_ff}.get(k)
            disp = t.label(k) if disp is None else disp
            full[k].append(abs_rel(disp, gt, cfg.width, cfg.baseline))
            b = abs_rel(disp, gt, cfg.width, cfg.baseline, occ)
            if b is not None:
                band[k].append(b)
        for k in cover:
            cover[k].append(float((getattr(t, k) < 0.5).float().mean()))
    return {
        "checkpoint": str(ckpt), "stage": meta.get("stage"), "step": meta.get("step"),
        "size": [cfg.width, cfg.height], "planes": cfg.n_planes, "frames": len(lines),
        "abs_rel": {k: float(np.mean(v)) for k, v in full.items()},
        "abs_rel_occlusion_band": {k: float(np.mean(v)) if v else None for k, v in band.items()},
        "frames_with_band": len(band["pp"]),
        "band_fraction": float(np.mean(differ)),
        "mask_fraction_below_half": {k: float(np.mean(v)) for k, v in cover.items()},
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--work", type=Path, default=Path("/tmp/planedepth_distill_bench"))
    ap.add_argument("--data", type=Path, default=None, help="existing synthetic world (skips preparation)")
    ap.add_argument("--ckpt", type=Path, default=None, help="existing teacher checkpoint (skips preparation)")
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--max-frames", type=int, default=40)
    ap.add_argument("--json", type=Path, default=OUT)
    args = ap.parse_args()
    torch.set_num_threads(1)
    times: dict[str, float] = {}
    if args.data is None or args.ckpt is None:
        args.data, args.ckpt, times = prepare(args.work, args.seed)
    t0 = time.time()
    res = score(args.data, args.ckpt, args.data / "splits" / "test_files.txt", args.max_frames)
    times["score_s"] = time.time() - t0
    res.update({"times": times, "host": platform.node(), "load_avg": os.getloadavg(), "torch": torch.__version__})
    print(f"teacher {res['checkpoint']} (stage {res['stage']}, step {res['step']}, {res['size'][0]}x"
          f"{res['size'][1]}, {res['planes']} planes), {res['frames']} test frames")
    print(f"{'label':<12}{'Abs Rel':>10}{'Abs Rel (bands)':>18}   bands = {res['band_fraction']:.4f} of the pixels")
    for k, v in res["abs_rel"].items():
        b = res["abs_rel_occlusion_band"][k]
        print(f"{k:<12}{v:>10.4f}{(f'{b:.4f}' if b is not None else '-'):>18}")
    print("fraction of pixels with mask < 0.5:", {k: round(v, 4) for k, v in res["mask_fraction_below_half"].items()})
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(res, indent=2) + "\n")
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
