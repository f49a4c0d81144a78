"""bench/ab: two builds of the `planedepth` CLI on the same data, interleaved, for a change
that must not move speed (a refactor): export-gt, eval, infer and eval --model wall time per build.

    cargo build --release -p planedepth-cli                       # the new build
    (cd OLD_CHECKOUT && CARGO_TARGET_DIR=/tmp/old cargo build --release -p planedepth-cli)
    .venv/bin/python -m bench.ab --old /tmp/old/release/planedepth \
        [--new target/release/planedepth] [--frames 200] [--images 32] [--rounds 4] [--infer-outputs LIST]
        [--model-frames 24]

Per round every command runs once with each build, the order of the builds swapped every
other round; the table gives each build's median wall time and the median over rounds of the
old/new ratio of the same command in the same round (the machine's speed drifts by tens of
percent within a minute on a shared host, which cancels in the paired ratio). The data is the
fake KITTI tree of tests/reference (velodyne frames and disparity predictions) and KITTI-sized
copies of examples/ for infer with the bundled model; `eval --model` scores the bundled model on
a synthetic KITTI-layout test drive of `--model-frames` 1242x375 frames (planedepth_train.synth,
velodyne GT in memory). Writes bench/out/ab_cli_builds.json.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from PIL import Image

from tests.reference import fake_kitti as fk

REPO = Path(__file__).resolve().parents[2]


def make_data(work: Path, frames: int, images: int) -> dict[str, Path]:
    root, pred, img = work / "kitti", work / "pred", work / "images"
    pred.mkdir(parents=True)
    img.mkdir()
    split = fk.write_fake_kitti(root, frames, 120_000, improved_dir=None)
    for i in range(frames):
        np.save(pred / f"{i:06d}.npy", fk.synthetic_prediction(None, 1280, 384, "disparity", seed=i))
    srcs = sorted((REPO / "examples").glob("*.png"))
    for i in range(images):
        im = Image.open(srcs[i % len(srcs)]).convert("RGB").resize((1242, 375))
        im.save(img / f"{i:04d}.png")
    return {"root": root, "split": split, "pred": pred, "images": img}


def commands(binary: str, d: dict[str, Path], work: Path, tag: str, outputs: str) -> dict[str, list[str]]:
    gt = work / f"gt_{tag}"
    cmds = {
        "export-gt": [
            binary,
            "export-gt",
            "--kitti-root",
            str(d["root"]),
            "--split",
            str(d["split"]),
            "--out",
            str(gt),
            "--overwrite",
        ],
        "eval": [
            binary,
            "eval",
            "--gt",
            str(gt),
            "--pred",
            str(d["pred"]),
            "--pred-kind",
            "disparity",
            "--json",
            str(work / f"metrics_{tag}.json"),
        ],
        "infer": [
            binary,
            "infer",
            str(d["images"]),
            "--out",
            str(work / f"infer_{tag}"),
            "--overwrite",
            "--threads",
            "2",
        ]
        + (["--outputs", outputs] if outputs else []),
    }
    if "world" in d:
        w = d["world"]
        cmds["eval-model"] = [
            binary,
            "eval",
            "--model",
            str(REPO / "models" / "planedepth-tiny-synth.onnx"),
            "--kitti-root",
            str(w),
            "--split",
            str(w / "splits" / "test_files.txt"),
            "--threads",
            "2",
            "--quiet",
            "--json",
            str(work / f"model_metrics_{tag}.json"),
        ]
    return cmds


def model_world(out: Path, frames: int) -> Path:
    """A synthetic KITTI-layout world with one test drive of `frames` 1242x375 frames."""
    cmd = [
        sys.executable,
        "-m",
        "planedepth_train.synth",
        "--out",
        str(out),
        "--drives",
        "2",
        "--test-drives",
        "1",
        "--frames",
        str(frames),
        "--width",
        "1242",
        "--height",
        "375",
        "--lidar",
        "test",
        "--seed",
        "5",
        "--workers",
        "2",
    ]
    subprocess.run(cmd, check=True, capture_output=True)
    return out


def timed(cmd: list[str]) -> float:
    """Wall seconds of `cmd`, after flushing the page cache's dirty pages: export-gt writes
    about 1.3 GB at 697 frames, and the next command would otherwise pay for its write-back."""
    os.sync()
    t = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        sys.exit(f"{' '.join(cmd)} failed:\n{r.stderr[-2000:]}")
    return time.perf_counter() - t


def report(a: argparse.Namespace, builds: dict, times: dict, load0: tuple, same: bool) -> None:
    """Prints the table and writes the JSON."""
    lines = ["| command | old s (median) | new s (median) | old / new (paired median) |", "|---|---|---|---|"]
    rows = {}
    for cmd in builds["old"]:
        o, n = times["old"][cmd], times["new"][cmd]
        ratio = statistics.median(x / y for x, y in zip(o, n))
        rows[cmd] = {"old_s": o, "new_s": n, "paired_ratio": ratio}
        lines.append(f"| {cmd} | {statistics.median(o):.2f} | {statistics.median(n):.2f} | {ratio:.3f} |")
    print("\n".join(lines))
    print(f"eval metrics identical between the builds: {same}; load average {load0[0]:.2f} -> {os.getloadavg()[0]:.2f}")
    a.json.parent.mkdir(parents=True, exist_ok=True)
    a.json.write_text(
        json.dumps(
            {
                "old": a.old,
                "new": a.new,
                "frames": a.frames,
                "images": a.images,
                "rounds": a.rounds,
                "rows": rows,
                "metrics_identical": same,
                "load": [load0, os.getloadavg()],
                "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
            },
            indent=1,
        )
        + "\n"
    )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--old", required=True, help="the build before the change")
    ap.add_argument("--new", default=str(REPO / "target" / "release" / "planedepth"))
    ap.add_argument("--frames", type=int, default=200)
    ap.add_argument("--images", type=int, default=32)
    ap.add_argument("--rounds", type=int, default=4)
    ap.add_argument("--infer-outputs", default="", help="infer's --outputs (default: the CLI's default)")
    ap.add_argument("--work", type=Path, default=Path("/tmp/planedepth-ab-cli"))
    ap.add_argument("--json", type=Path, default=REPO / "bench" / "out" / "ab_cli_builds.json")
    ap.add_argument("--model-frames", type=int, default=24, help="frames of the eval --model world (0: none)")
    a = ap.parse_args()
    if a.work.exists():
        shutil.rmtree(a.work)
    print(f"generating {a.frames} frames and {a.images} images in {a.work} ...", flush=True)
    data = make_data(a.work, a.frames, a.images)
    if a.model_frames > 0:
        data["world"] = model_world(a.work / "world", a.model_frames)
    builds = {b: commands(path, data, a.work, b, a.infer_outputs) for b, path in (("old", a.old), ("new", a.new))}
    times: dict[str, dict[str, list[float]]] = {b: {c: [] for c in builds[b]} for b in builds}
    load0 = os.getloadavg()
    for r in range(a.rounds + 1):  # round 0 warms the page cache and is not counted
        for cmd in builds["old"]:
            for b in ("old", "new") if r % 2 else ("new", "old"):
                t = timed(builds[b][cmd])
                if r > 0:
                    times[b][cmd].append(t)
        print(f"round {r}/{a.rounds} done", flush=True)
    same = all(
        json.loads((a.work / f"{kind}_old.json").read_text()) == json.loads((a.work / f"{kind}_new.json").read_text())
        for kind in ("metrics", "model_metrics")
        if (a.work / f"{kind}_old.json").exists()
    )
    report(a, builds, times, load0, same)
    shutil.rmtree(a.work)
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
