"""bench/distill: accuracy of the three self-distillation labels (paper Table "distillation label").

On a synthetic KITTI-layout world (dense true depth; 3 drives x 40 frames at 640x192, one test
drive) and a briefly trained tiny stage-1 -> stage-2 model (32 planes, 192x64), scores the labels
"pp", "unilateral" and "bilateral" and the teacher's own d and d_ff against the true depth, on the
mask bands and on the geometrically true occlusion bands, with the labels rebuilt from the true
masks and the teacher's look offset (`bench/distill/labels.py` says what each number is).

  # everything (synth world, a few minutes of niced CPU training, scoring):
  python -m bench.distill --work /tmp/sd_bench
  # score an existing world and checkpoint only:
  python -m bench.distill --data DIR --ckpt RUN/last.ckpt

Prints a table and writes bench/out/distill.json (or --json PATH); `--picture PNG
[--picture-frame N]` also draws one test frame (`bench/distill/picture.py`).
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

import torch

from planedepth_train.checkpoint import model_from_checkpoint
from planedepth_train.data import read_split

from .labels import BAND, SIDES, score_labels
from .picture import draw

REPO = Path(__file__).resolve().parents[2]
OUT = REPO / "bench" / "out" / "distill.json"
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
    times = {
        "synth_s": sh(
            [
                py,
                "-m",
                "planedepth_train.synth",
                "--out",
                str(data),
                "--drives",
                "3",
                "--frames",
                "40",
                "--seed",
                str(seed),
                "--width",
                "640",
                "--height",
                "192",
                "--lidar",
                "none",
            ]
        )
    }
    base = [
        py,
        "-m",
        "planedepth_train.train",
        "--config",
        "tiny",
        "--data-root",
        str(data),
        "--train-split",
        str(data / "splits" / "train_files.txt"),
    ]
    times["stage1_s"] = sh([*base, "--out", str(work / "s1"), *S1, *PLANES])
    times["stage2_s"] = sh(
        [*base, "--stage", "2", "--init-from", str(work / "s1" / "last.ckpt"), "--out", str(work / "s2"), *S2, *PLANES]
    )
    return data, work / "s2" / "last.ckpt", times


def score(data: Path, ckpt: Path, split: Path, max_frames: int) -> dict:
    """`labels.score_labels` on the first `max_frames` lines of `split`."""
    model, cfg, meta = model_from_checkpoint(ckpt)
    res = score_labels(model, cfg, data, read_split(split)[:max_frames])
    return {"checkpoint": str(ckpt), "stage": meta.get("stage"), "step": meta.get("step"), **res}


def report(res: dict) -> None:
    """Print the tables of a score() result."""
    print(
        f"teacher {res['checkpoint']} (stage {res['stage']}, step {res['step']}, {res['size'][0]}x"
        f"{res['size'][1]}, {res['planes']} planes), {res['frames']} test frames"
    )
    by_true = res.get("abs_rel_by_true_region")
    head = f"{'label':<24}{'Abs Rel':>9}{'mask bands':>12}"
    if by_true:
        head += "".join(f"{SIDES[r]:>11}" for r in SIDES) + f"{'rest':>9}"
    print(head + f"   (mask bands: M_RL or M_LR < {BAND}, {res['band_fraction']:.4f} of the pixels)")
    for k, v in res["abs_rel"].items():
        b = res["abs_rel_occlusion_band"].get(k)
        row = f"{k:<24}{v:>9.4f}{(f'{b:.4f}' if b is not None else '-'):>12}"
        if by_true:
            row += "".join(f"{by_true[k][r]:>11.4f}" if by_true[k][r] is not None else f"{'-':>11}" for r in SIDES)
            row += f"{by_true[k]['rest']:>9.4f}"
        print(row)
    print("fraction of pixels with mask < 0.5:", {k: round(v, 4) for k, v in res["mask_fraction_below_half"].items()})
    lo = res["look_offset_px"]
    print(
        f"receptive-field centroid minus pixel (network px, + = draws on content to the right; {lo['frames']} frames):"
        f" d {lo['d']:+.2f}, d_ff {lo['d_ff']:+.2f}"
    )
    if by_true:
        print("true occlusion bands (share of pixels):", {k: round(v, 4) for k, v in res["true_band_fraction"].items()})
        for k, v in res["mask_localisation"].items():
            print(f"{k} < 0.5 against {v['against']}: precision {v['precision']:.3f}, recall {v['recall']:.3f}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--work", type=Path, default=Path("/tmp/planedepth_distill_bench"))
    ap.add_argument("--data", type=Path, default=None, help="existing synthetic world (skips preparation)")
    ap.add_argument("--ckpt", type=Path, default=None, help="existing teacher checkpoint (skips preparation)")
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--max-frames", type=int, default=40)
    ap.add_argument("--json", type=Path, default=OUT)
    ap.add_argument(
        "--picture",
        type=Path,
        default=None,
        help="also write the picture panel (bench/distill/picture.py) of one test frame to this PNG",
    )
    ap.add_argument("--picture-frame", type=int, default=0, help="index in the test split of the --picture frame")
    args = ap.parse_args()
    torch.set_num_threads(1)
    times: dict[str, float] = {}
    if args.data is None or args.ckpt is None:
        args.data, args.ckpt, times = prepare(args.work, args.seed)
    t0 = time.time()
    res = score(args.data, args.ckpt, args.data / "splits" / "test_files.txt", args.max_frames)
    times["score_s"] = time.time() - t0
    res.update({"times": times, "host": platform.node(), "load_avg": os.getloadavg(), "torch": torch.__version__})
    report(res)
    args.json.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.json.with_name(args.json.name + ".tmp")
    tmp.write_text(json.dumps(res, indent=2) + "\n")
    tmp.replace(args.json)
    print(f"wrote {args.json}")
    if args.picture is not None:
        try:
            pic = draw(args.data, args.ckpt, args.data / "splits" / "test_files.txt", args.picture_frame, args.picture)
        except ValueError as e:
            raise SystemExit(f"error: --picture: {e}") from None
        print(f"wrote {pic}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
