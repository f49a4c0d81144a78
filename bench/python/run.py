"""Python `planedepth.Predictor.predict` against `planedepth infer`'s network-plus-composition
throughput on the same KITTI-size frames, model, batch and threads, interleaved.

    .venv/bin/python -m bench.python [--frames 32] [--threads 2] [--batch 4] [--rounds 3]

The CLI side is `infer --outputs depth-npy --timings`: its network wall time plus the resize and
composition thread-seconds divided by the threads (the work `predict` does, without file
decoding and writing). The Python side is the wall time of `predict` on lists of `--batch`
decoded arrays (resize, network, composition and the resize back to the input size). The ratio
is CLI seconds / Python seconds per frame (>= 1: Python is not slower); the median over rounds
counts. Writes bench/out/python.json.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np
from PIL import Image

REPO = Path(__file__).resolve().parents[2]
MODEL = REPO / "models" / "planedepth-tiny-synth.onnx"


def frames(d: Path, n: int) -> list[np.ndarray]:
    """`n` KITTI-size (1242x375) copies of the examples, written to `d` and returned as arrays."""
    srcs = sorted((REPO / "examples").glob("synth_*.png"))
    out = []
    for i in range(n):
        im = Image.open(srcs[i % len(srcs)]).convert("RGB").resize((1242, 375))
        im.save(d / f"{i:04d}.png")
        out.append(np.asarray(im))
    return out


def cli_seconds(binary: str, inputs: Path, work: Path, threads: int, batch: int) -> float:
    t = work / "t.json"
    cmd = [
        binary,
        "infer",
        str(inputs),
        "--out",
        str(work / "o"),
        "--model",
        str(MODEL),
        "--outputs",
        "depth-npy",
        "--threads",
        str(threads),
        "--batch",
        str(batch),
        "--overwrite",
        "--quiet",
        "--timings",
        str(t),
    ]
    subprocess.run(cmd, check=True, capture_output=True)
    j = json.loads(t.read_text())
    s = j["stages"]
    return (j["network_wall_s"] + (s["resize"]["thread_s"] + s["compose"]["thread_s"]) / threads) / j["images"]


def python_seconds(predictor, arrays: list[np.ndarray], batch: int) -> float:
    t0 = time.perf_counter()
    for i in range(0, len(arrays), batch):
        predictor.predict(arrays[i : i + batch])
    return (time.perf_counter() - t0) / len(arrays)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=32)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--batch", type=int, default=4)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--binary", default=str(REPO / "target" / "release" / "planedepth"))
    args = ap.parse_args()
    os.environ["RAYON_NUM_THREADS"] = str(args.threads)
    import planedepth

    predictor = planedepth.Predictor(MODEL, threads=args.threads)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        (work / "in").mkdir()
        arrays = frames(work / "in", args.frames)
        python_seconds(predictor, arrays[: args.batch], args.batch)  # warm-up
        for r in range(args.rounds):
            first_cli = r % 2 == 0
            a = cli_seconds(args.binary, work / "in", work, args.threads, args.batch) if first_cli else None
            p = python_seconds(predictor, arrays, args.batch)
            c = a if first_cli else cli_seconds(args.binary, work / "in", work, args.threads, args.batch)
            rows.append({"cli_s_per_frame": c, "python_s_per_frame": p, "ratio": c / p})
            print(f"round {r}: CLI {1e3 * c:.1f} ms/frame, Python {1e3 * p:.1f} ms/frame, ratio {c / p:.3f}")
    ratio = statistics.median(r["ratio"] for r in rows)
    print("| frames | threads | batch | CLI network+composition ms/frame | Python predict ms/frame | ratio |")
    print(
        f"| {args.frames} | {args.threads} | {args.batch} | "
        f"{1e3 * statistics.median(r['cli_s_per_frame'] for r in rows):.1f} | "
        f"{1e3 * statistics.median(r['python_s_per_frame'] for r in rows):.1f} | **{ratio:.3f}** |"
    )
    out = REPO / "bench" / "out" / "python.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    doc = {
        "rounds": rows,
        "median_ratio": ratio,
        "frames": args.frames,
        "threads": args.threads,
        "batch": args.batch,
        "load_average": os.getloadavg(),
        "machine": os.uname().machine,
    }
    out.write_text(json.dumps(doc, indent=2) + "\n")
    print(f"wrote {out}")
    return 0
