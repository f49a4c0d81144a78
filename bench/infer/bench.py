"""Benchmark: `planedepth infer` (ONNX Runtime + planedepth-core) vs a PyTorch-eager script doing
the same job (bench/infer/torch_infer.py) on the same model, images and thread count.

    .venv/bin/python bench/infer/bench.py [--images 64] [--threads 2] [--batch 4] [--configs tiny,paper]

For each config a randomly initialised network is exported at 640x192 (speed does not depend on
the weights). Prints a table (images/s of both, the ratio, the share of the Rust pipeline's wall
time spent outside the network, and the max relative depth difference between the two) and
writes bench/out/infer/results.json (the latest row per config is kept).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from PIL import Image

REPO = Path(__file__).resolve().parents[2]
OUT = REPO / "bench" / "out" / "infer"


def make_inputs(d: Path, n: int) -> None:
    """n KITTI-sized (1242x375) frames from examples/, each with its own brightness."""
    d.mkdir(parents=True, exist_ok=True)
    srcs = sorted((REPO / "examples").glob("*.png"))
    for i in range(n):
        p = d / f"frame_{i:04d}.png"
        if p.exists():
            continue
        a = np.asarray(Image.open(srcs[i % len(srcs)]).convert("RGB").resize((1242, 375), Image.BICUBIC), np.float32)
        a = np.clip(a * (0.8 + 0.4 * (i / max(n - 1, 1))), 0, 255).astype(np.uint8)
        Image.fromarray(a).save(p, compress_level=1)


def run(cmd: list[str], env: dict[str, str]) -> tuple[float, str, str]:
    t0 = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO, env=env)
    wall = time.perf_counter() - t0
    if r.returncode != 0:
        sys.exit(f"failed: {' '.join(cmd)}\n{r.stderr[-3000:]}")
    return wall, r.stdout, r.stderr


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--images", type=int, default=64)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--batch", type=int, default=4)
    ap.add_argument("--configs", default="tiny,paper")
    ap.add_argument("--repeat", type=int, default=1, help="interleaved runs per side; the best counts")
    ap.add_argument("--binary", default=str(REPO / "target" / "release" / "planedepth"))
    args = ap.parse_args()
    py = sys.executable
    env = {**os.environ, "OMP_NUM_THREADS": str(args.threads)}
    inputs = OUT / "inputs"
    make_inputs(inputs, args.images)
    rows = []
    for cfg in args.configs.split(","):
        model = OUT / f"{cfg}-random-640x192.onnx"
        if not model.exists():
            run([py, "-m", "planedepth_train.export", "--random-init", cfg, "--seed", "0", "--out", str(model)], env)
        rust_out, torch_out = OUT / f"rust-{cfg}", OUT / f"torch-{cfg}"
        rust_ips, torch_ips, net_share, wall, t = 0.0, 0.0, 0.0, 0.0, {}
        for _ in range(args.repeat):  # interleaved; the best run of each side counts
            w_s, _, err = run([args.binary, "infer", str(inputs), "--out", str(rust_out), "--model", str(model),
                               "--outputs", "depth-npy", "--batch", str(args.batch), "--threads", str(args.threads),
                               "--overwrite"], env)
            m = re.search(r"done (\d+),.*: ([0-9.]+) images/s \(network ([0-9.]+)% of the pipeline time\)", err)
            if not m or int(m.group(1)) != args.images:
                sys.exit(f"unexpected planedepth output:\n{err}")
            if float(m.group(2)) > rust_ips:
                rust_ips, net_share, wall = float(m.group(2)), float(m.group(3)) / 100, w_s
            _, out, _ = run([py, str(REPO / "bench" / "infer" / "torch_infer.py"), "--random-init", cfg, "--seed", "0",
                             "--inputs", str(inputs), "--out", str(torch_out), "--batch", str(args.batch),
                             "--threads", str(args.threads)], env)
            tt = json.loads(out.strip().splitlines()[-1])
            if tt["images"] / tt["wall_s"] > torch_ips:
                torch_ips, t = tt["images"] / tt["wall_s"], tt
        rel = 0.0
        for f in sorted(rust_out.glob("*_depth.npy")):
            a, b = np.load(f), np.load(torch_out / f.name)
            rel = max(rel, float(np.max(np.abs(a - b) / b)))
        rows.append({
            "config": cfg, "images": args.images, "threads": args.threads, "batch": args.batch, "repeat": args.repeat,
            "rust_images_per_s": rust_ips, "torch_images_per_s": torch_ips, "ratio": rust_ips / torch_ips,
            "rust_share_outside_network": 1 - net_share, "rust_process_wall_s": wall,
            "torch_forward_share": t["net_s"] / t["wall_s"], "max_rel_depth_diff": rel,
        })
    print(f"{'config':8} {'rust img/s':>10} {'torch img/s':>11} {'ratio':>6} {'rust outside net':>16} {'max rel diff':>12}")
    for r in rows:
        print(f"{r['config']:8} {r['rust_images_per_s']:10.2f} {r['torch_images_per_s']:11.2f} {r['ratio']:6.2f} "
              f"{100 * r['rust_share_outside_network']:15.1f}% {r['max_rel_depth_diff']:12.2e}")
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    for r in rows:
        r["load_average_1min_at_end"] = load
    path = OUT / "results.json"
    kept = json.loads(path.read_text()).get("rows", []) if path.exists() else []
    rows = [r for r in kept if r["config"] not in {x["config"] for x in rows}] + rows  # latest per config
    result = {"machine": platform.processor() or platform.machine(), "cpus": os.cpu_count(), "rows": rows}
    print(f"load average (1 min) at the end: {load}")
    path.write_text(json.dumps(result, indent=1) + "\n")
    print(f"wrote {OUT / 'results.json'}")


if __name__ == "__main__":
    main()
