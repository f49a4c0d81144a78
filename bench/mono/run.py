"""Benchmark: stereo vs mono vs MS training on synthetic sequences (known depth AND poses).

    .venv/bin/python -m bench.mono [--data DIR] [--steps 60] [--modes stereo,mono,ms]
                                       [--mono-scale pose_prior] [--out bench/out/mono.json]

Generates a small synthetic world if DIR has none (4 drives x 24 frames at 414x125, seed 3,
the last drive is the test drive), trains the tiny model for the SAME number of steps in each
mode at 192x64 (17 vertical + 6 ground planes, disparity range scaled to the width), then on the
test drive reports

- depth Abs Rel (Garg crop, 80 m cap; raw metric and median-scaled), as `planedepth eval` does;
- pose errors of the pose network (mono / ms) on every test frame pair (t, t+1) against the true
  poses: translation error |t - t_gt| (m), rotation error (deg), and the same for the trivial
  "no motion" and "mean training motion" predictors, so the numbers have a yardstick.

Prints a table and writes the JSON. CPU-only runs are far too short to reach paper numbers;
the JSON records the steps, the wall time and the load average with every result.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np
import torch

from planedepth_train.checkpoint import load_checkpoint, model_from_checkpoint
from planedepth_train.data import gt_path, image_path, load_depth_png, load_image, read_split, resize_image
from planedepth_train.metrics import abs_rel, mean_score
from planedepth_train.models.pose import build_pose_net, rotation_from_axisangle
from planedepth_train.predict import predict
from planedepth_train.rectify import full_grid
from planedepth_train.sequence_data import SplitLine, read_poses, relative_pose
from planedepth_train.synth.__main__ import main as synth_main
from planedepth_train.train import main as train_main

W, H = 192, 64
MODEL = [
    "width=192",
    "height=64",
    "n_vertical=17",
    "n_ground=6",
    "d_min=0.6",
    "d_max=90",
    "batch_size=2",
    "flip_right=false",
    "log_every=5",
    "ckpt_every=1000",
    "lr=2e-4",
]


def ensure_world(root: Path) -> None:
    if (root / "synth_config.json").is_file():
        return
    rc = synth_main(
        [
            "--out",
            str(root),
            "--drives",
            "4",
            "--frames",
            "24",
            "--seed",
            "3",
            "--width",
            "414",
            "--height",
            "125",
            "--lidar",
            "none",
            "--workers",
            "1",
        ]
    )
    if rc:
        sys.exit(f"synthetic world generation failed ({rc})")


def depth_errors(ckpt: Path, root: Path, lines: list[SplitLine]) -> dict[str, float | None]:
    """Mean Abs Rel on the test lines, raw metric and median-scaled (`planedepth eval` protocol)."""
    model, cfg, _ = model_from_checkpoint(ckpt)
    raw, med = [], []
    for line in lines:
        gt = load_depth_png(gt_path(root, line))
        depth = predict(model, cfg, load_image(image_path(root, line, "l")), gt.shape).depth
        raw.append(abs_rel(gt, depth))
        med.append(abs_rel(gt, depth, median_scaling=True))
    return {"abs_rel": mean_score(raw), "abs_rel_median_scaled": mean_score(med)}


def rot_deg(r: np.ndarray) -> float:
    return math.degrees(math.acos(max(-1.0, min(1.0, (np.trace(r) - 1.0) / 2.0))))


@torch.no_grad()
def pose_errors(ckpt: Path, root: Path, lines: list[SplitLine], mean_t: np.ndarray) -> dict[str, float]:
    state = load_checkpoint(ckpt)
    cfg = state["config"]
    net = build_pose_net(cfg["num_ep"], cfg["pose_npe"])
    net.load_state_dict(state["pose_net"])
    net.eval()
    te, re, te_scaled, te_zero, te_mean = [], [], [], [], []
    grid = full_grid(1, H, W)
    for line in lines:
        poses = read_poses(root / line.folder / "poses.txt")
        gt = relative_pose(poses, line.frame, line.frame + 1)
        a = resize_image(load_image(image_path(root, line, "l"))[None], H, W)
        b = resize_image(load_image(image_path(root, SplitLine(line.folder, line.frame + 1, "l"), "l"))[None], H, W)
        aa, t = net(a, b, grid)
        r = rotation_from_axisangle(aa.double())[0].numpy()
        t = t[0].double().numpy()
        tg = gt[:3, 3]
        te.append(float(np.linalg.norm(t - tg)))
        te_scaled.append(float(np.linalg.norm(t * np.linalg.norm(tg) / max(np.linalg.norm(t), 1e-9) - tg)))
        re.append(rot_deg(r @ gt[:3, :3].T))
        te_zero.append(float(np.linalg.norm(tg)))
        te_mean.append(float(np.linalg.norm(mean_t - tg)))
    return {
        "t_err_m": float(np.mean(te)),
        "t_err_norm_rescaled_m": float(np.mean(te_scaled)),
        "r_err_deg": float(np.mean(re)),
        "t_err_zero_motion_m": float(np.mean(te_zero)),
        "t_err_mean_motion_m": float(np.mean(te_mean)),
        "pairs": len(lines),
    }


def mean_training_motion(root: Path, lines: list[SplitLine]) -> np.ndarray:
    ts = []
    for line in lines:
        poses = read_poses(root / line.folder / "poses.txt")
        ts.append(relative_pose(poses, line.frame, line.frame + 1)[:3, 3])
    return np.mean(ts, axis=0)


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--data", type=Path, default=Path("/tmp/mono_bench/synth"))
    p.add_argument("--runs", type=Path, default=Path("/tmp/mono_bench/runs"))
    p.add_argument("--steps", type=int, default=60)
    p.add_argument("--modes", default="stereo,mono,ms")
    p.add_argument("--mono-scale", default="pose_prior", choices=["pose_prior", "ground"])
    p.add_argument("--out", type=Path, default=Path("bench/out/mono.json"))
    p.add_argument("--set", nargs="*", default=[], help="extra key=value config overrides for every mode")
    p.add_argument(
        "--threads",
        type=int,
        default=max(1, min(2, os.cpu_count() or 1)),
        help="torch threads (1 is faster on a busy machine)",
    )
    return p.parse_args(argv)


def run_mode(args: argparse.Namespace, mode: str, test: list[SplitLine], mean_t: np.ndarray) -> dict | None:
    """Train one mode, then its depth (and, with temporal sources, pose) errors; None on failure."""
    run = args.runs / mode
    train_split = args.data / "splits" / "train_files.txt"
    t0 = time.time()
    data = ["--data-root", str(args.data), "--train-split", str(train_split), "--out", str(run)]
    over = [*MODEL, f"mono_scale={args.mono_scale}", *args.set]
    rc = train_main(["--config", "tiny", *data, "--mode", mode, "--steps", str(args.steps), *over])
    if rc:
        print(f"{mode}: training failed ({rc})", file=sys.stderr)
        return None
    res = {
        "mode": mode,
        "steps": args.steps,
        "train_wall_s": round(time.time() - t0, 1),
        "scale": "stereo baseline" if mode != "mono" else args.mono_scale,
        **depth_errors(run / "last.ckpt", args.data, test),
    }
    if mode != "stereo":
        res.update(pose_errors(run / "last.ckpt", args.data, test, mean_t))
    res["load_avg_1m"] = os.getloadavg()[0]
    return res


def print_table(results: list[dict]) -> None:
    print(
        f"\n{'mode':7} {'steps':>5} {'wall s':>7} {'AbsRel':>7} {'AbsRel(med)':>11} {'t err m':>8} "
        f"{'t err(|t| gt)':>13} {'r err deg':>9} {'t0 err':>7} {'tmean err':>9}"
    )
    for r in results:

        def f(k: str, fmt: str = "{:.3f}", r: dict = r) -> str:
            return fmt.format(r[k]) if k in r else "-"

        print(
            f"{r['mode']:7} {r['steps']:>5} {r['train_wall_s']:>7} {f('abs_rel'):>7} {f('abs_rel_median_scaled'):>11} "
            f"{f('t_err_m'):>8} {f('t_err_norm_rescaled_m'):>13} {f('r_err_deg'):>9} "
            f"{f('t_err_zero_motion_m'):>7} {f('t_err_mean_motion_m'):>9}"
        )


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    torch.set_num_threads(args.threads)
    ensure_world(args.data)
    test = [SplitLine(x.folder, x.frame, "l") for x in read_split(args.data / "splits" / "test_files.txt")]
    mean_t = mean_training_motion(args.data, read_split(args.data / "splits" / "train_files.txt"))
    results = []
    for mode in args.modes.split(","):
        res = run_mode(args, mode, test, mean_t)
        if res is not None:
            results.append(res)
            print(json.dumps(res), flush=True)
    print_table(results)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.out.with_suffix(".json.tmp")
    doc = {"data": str(args.data), "size": [W, H], "model_overrides": MODEL + args.set, "results": results}
    tmp.write_text(json.dumps(doc, indent=2) + "\n")
    os.replace(tmp, args.out)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
