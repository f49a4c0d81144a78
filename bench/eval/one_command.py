"""bench/eval one-command path: `planedepth eval --model` against the three-step path
(infer -> export-gt -> eval, with the name-linking step between them) and a PyTorch eager
evaluation loop doing the same job, same model, same frames, same threads, in one run.

The data is bench/eval's KITTI-size stand-in of the Eigen test split (default 697 frames at
1242x375, 120k velodyne points each, tests/reference/fake_kitti.py) plus one 1242x375 PNG per
frame (the bundled examples/ frames, resized, each with its own brightness). The model is a
randomly initialised `tiny` network exported at 640x192 (speed does not depend on the weights;
the PyTorch loop builds the same network from the same seed).

Timed, interleaved `--repeat` times (best of the rounds is reported); before each round every
input file is read once (page cache warm for all paths), and every second round runs the paths
in reverse order, so that neither a cold cache nor always running first favours a path:

  one (gt given)   planedepth eval --model M --kitti-root R --split S --gt GT_DIR
  one (from raw)   planedepth eval --model M --kitti-root R --split S     (velodyne GT in memory)
  three-step       planedepth infer --outputs disp-npy ; link NNNNNN.npy names ;
                   planedepth eval --gt GT_DIR --pred-kind disparity     (+ planedepth export-gt)
  torch loop       the official evaluate_depth_HR.py procedure: the network in PyTorch eager
                   (training-loader resize, official composition), disparity at the network width,
                   numpy metrics (tests/reference/protocol.py), GT read from GT_DIR
                   (`python -m bench.eval.torch_loop`, bench/eval/torch_loop.py)

"gt given" compares one-command with `--gt`, infer + link + eval and the torch loop, all reading
the GT exported once (as the official script reads gt_depths.npz); "from raw" compares
one-command without `--gt` with infer + export-gt + link + eval.

    cargo build --release -p planedepth-cli
    .venv/bin/python -m bench.eval.one_command [--frames 697] [--threads 2] [--repeat 1]

Writes bench/out/eval_one_command.json.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image

from tests.reference import fake_kitti

REPO = Path(__file__).resolve().parents[2]
PY = sys.executable


class LoadSampler(threading.Thread):
    """Samples the 1-minute load average every 2 s while the timed runs go on."""

    def __init__(self) -> None:
        super().__init__(daemon=True)
        self.samples: list[float] = []
        self.stop = threading.Event()

    def run(self) -> None:
        while not self.stop.is_set():
            self.samples.append(os.getloadavg()[0])
            self.stop.wait(2.0)


def timed(cmd: list, env: dict | None = None) -> float:
    t = time.perf_counter()
    r = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, env=env)
    dt = time.perf_counter() - t
    if r.returncode != 0:
        sys.exit(f"{' '.join(map(str, cmd))} failed:\n{r.stderr[-3000:]}")
    return dt


def warm_cache(dirs: list[Path]) -> float:
    """Read every file under `dirs` once (into the page cache); the seconds it took."""
    t = time.perf_counter()
    for d in dirs:
        for f in sorted(d.rglob("*")):
            if f.is_file():
                with f.open("rb") as fh:
                    while fh.read(1 << 20):
                        pass
    return time.perf_counter() - t


def write_images(root: Path, lines: list[list[str]]) -> None:
    srcs = sorted((REPO / "examples").glob("*.png"))
    base = [np.asarray(Image.open(s).convert("RGB").resize((1242, 375), Image.BICUBIC), np.float32) for s in srcs]
    for i, (folder, frame, _) in enumerate(lines):
        d = root / folder / "image_02" / "data"
        d.mkdir(parents=True, exist_ok=True)
        a = np.clip(base[i % len(base)] * (0.8 + 0.4 * (i / max(len(lines) - 1, 1))), 0, 255).astype(np.uint8)
        Image.fromarray(a).save(d / f"{int(frame):010d}.png", compress_level=1)


@dataclass
class Data:
    """The generated frames, model and GT of one bench run."""

    root: Path
    split: Path
    rel: list[Path]  # the PNG of each split line, relative to root
    model: Path
    gt: Path
    inputs: Path  # the list file of `infer --input-list`
    generate_s: float


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--frames", type=int, default=697)
    p.add_argument("--points", type=int, default=120_000)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--batch", type=int, default=4)
    p.add_argument("--repeat", type=int, default=1)
    p.add_argument("--work", type=Path, default=REPO / "bench" / "out" / "eval_one_command")
    p.add_argument("--binary", type=Path, default=REPO / "target" / "release" / "planedepth")
    p.add_argument("--keep-data", action="store_true")
    p.add_argument("--skip-torch", action="store_true", help="time the Rust paths only (no PyTorch loop)")
    return p.parse_args(argv)


def prepare(a: argparse.Namespace) -> Data:
    """Fake KITTI frames with PNGs, the random `tiny` export and the exported GT, in a fresh --work."""
    if a.work.exists():
        shutil.rmtree(a.work)
    root = a.work / "kitti"
    t0 = time.perf_counter()
    print(f"generating {a.frames} frames (velodyne + 1242x375 PNG) in {a.work} ...", flush=True)
    split = fake_kitti.write_fake_kitti(root, a.frames, a.points, improved_dir=None)
    lines = [ln.split() for ln in split.read_text().splitlines() if ln.strip()]
    write_images(root, lines)
    model = a.work / "tiny-random-640x192.onnx"
    subprocess.run(
        [
            PY,
            "-m",
            "planedepth_train.export",
            "--random-init",
            "tiny",
            "--seed",
            "0",
            "--out",
            str(model),
            "--width",
            "640",
            "--height",
            "192",
        ],
        check=True,
        capture_output=True,
    )
    gt = a.work / "gt"
    subprocess.run(
        [str(a.binary), "export-gt", "--kitti-root", str(root), "--split", str(split), "--out", str(gt)],
        check=True,
        capture_output=True,
    )
    rel = [Path(f) / "image_02" / "data" / f"{int(fr):010d}.png" for f, fr, _ in lines]
    inputs = a.work / "inputs.txt"
    inputs.write_text("\n".join(str(root / r) for r in rel) + "\n")
    gen_s = time.perf_counter() - t0
    print(f"data ready in {gen_s:.0f} s", flush=True)
    return Data(root, split, rel, model, gt, inputs, gen_s)


def three_step(a: argparse.Namespace, d: Data, r: dict[str, float]) -> None:
    """infer -> export-gt -> link NNNNNN.npy names -> eval, each step timed into `r`."""
    b, t, w = str(a.binary), str(a.threads), a.work
    pred, links, gt2 = w / "infer", w / "links", w / "gt2"
    for folder in (pred, links, gt2):
        if folder.exists():
            shutil.rmtree(folder)
    r["infer"] = timed(
        [
            b,
            "infer",
            "--input-list",
            d.inputs,
            "--out",
            pred,
            "--model",
            d.model,
            "--outputs",
            "disp-npy",
            "--threads",
            t,
            "--batch",
            str(a.batch),
        ]
    )
    r["export_gt"] = timed([b, "export-gt", "--kitti-root", d.root, "--split", d.split, "--out", gt2])
    tl = time.perf_counter()
    links.mkdir()
    for i, q in enumerate(d.rel):  # infer keeps the last path component only for list files
        (links / f"{i:06d}.npy").symlink_to(pred / f"{q.stem}_disp.npy")
    r["link"] = time.perf_counter() - tl
    r["eval"] = timed(
        [b, "eval", "--gt", d.gt, "--pred", links, "--pred-kind", "disparity", "--json", w / "three.json"]
    )


def torch_loop(a: argparse.Namespace, d: Data) -> tuple[float, dict]:
    """(wall seconds, result) of `python -m bench.eval.torch_loop` on the same frames and GT."""
    spec = {
        "threads": a.threads,
        "width": 640,
        "height": 192,
        "batch": a.batch,
        "gt": str(d.gt),
        "images": [str(d.root / q) for q in d.rel],
    }
    tt = time.perf_counter()
    out = subprocess.run(
        [PY, "-m", "bench.eval.torch_loop", json.dumps(spec)],
        capture_output=True,
        text=True,
        cwd=REPO,
        env={**os.environ, "OMP_NUM_THREADS": str(a.threads)},
    )
    if out.returncode != 0:
        sys.exit(f"torch loop failed:\n{out.stderr[-3000:]}")
    return time.perf_counter() - tt, json.loads(out.stdout.strip().splitlines()[-1])


def one_round(a: argparse.Namespace, d: Data, rnd: int) -> tuple[dict[str, float], dict | None]:
    """One timed round of every path (reversed order in every second round) and the torch loop."""
    load0 = os.getloadavg()[0]
    r: dict[str, float] = {}
    common = [
        str(a.binary),
        "eval",
        "--model",
        d.model,
        "--kitti-root",
        d.root,
        "--split",
        d.split,
        "--threads",
        str(a.threads),
        "--batch",
        str(a.batch),
    ]

    def one_gt_run() -> None:
        r["one_gt"] = timed([*common, "--gt", d.gt, "--json", a.work / "one_gt.json"])

    def one_raw_run() -> None:
        r["one_raw"] = timed([*common, "--json", a.work / "one_raw.json"])

    # Every input in the page cache before the round, and the order of the paths reversed
    # in every second round, so that no path pays for a cold cache or always runs first.
    r["warm"] = warm_cache([d.root, d.gt])
    order = [one_gt_run, lambda: three_step(a, d, r), one_raw_run]
    for run_path in order if rnd % 2 == 0 else order[::-1]:
        run_path()
    torch_res = None
    if not a.skip_torch:
        r["torch_loop"], torch_res = torch_loop(a, d)
        r["torch_net"] = torch_res["net_s"]
    r["load_start"], r["load_end"] = load0, os.getloadavg()[0]
    print(f"round {rnd + 1}: " + ", ".join(f"{k} {v:.2f}" for k, v in r.items()), flush=True)
    return r, torch_res


def print_table(
    a: argparse.Namespace, best: dict[str, float], three_gt: float, three_raw: float, loads: list[float]
) -> dict[str, float]:
    """The console table and the three ratios (returned)."""
    load, load_mean = max(loads), sum(loads) / len(loads)
    n = a.frames
    rows = [
        ("one-command, --gt", best["one_gt"]),
        ("infer + link + eval", three_gt),
        ("torch eager loop", best["torch_loop"]),
        ("one-command, from raw", best["one_raw"]),
        ("infer + export-gt + link + eval", three_raw),
    ]
    print(
        f"\n{n} frames 1242x375, tiny@640x192, {a.threads} threads, batch {a.batch} "
        f"(best of {a.repeat}; 1-min load average during the runs: mean {load_mean:.1f}, max {load:.1f}, "
        f"on {os.cpu_count()} CPUs)"
    )
    print(f"{'path':<34}{'wall':>8}{'frames/s':>10}")
    for name, s in rows:
        print(f"{name:<34}{s:>7.1f}s{n / s:>10.1f}")
    ratios = {
        "three_step_over_one_gt": three_gt / best["one_gt"],
        "three_step_over_one_raw": three_raw / best["one_raw"],
        "torch_over_one_gt": best["torch_loop"] / best["one_gt"],
    }
    print(f"three-step / one-command (GT given): {ratios['three_step_over_one_gt']:.2f}x  (target >= 1)")
    print(f"three-step / one-command (from raw): {ratios['three_step_over_one_raw']:.2f}x  (target >= 1)")
    print(f"torch loop / one-command (GT given): {ratios['torch_over_one_gt']:.2f}x  (target >= 2)")
    return ratios


def summarize(
    a: argparse.Namespace, d: Data, rounds: list[dict[str, float]], torch_res: dict | None, loads: list[float]
) -> dict:
    """Best times, ratios and metric agreement: printed, and returned as the JSON result."""
    best = {k: min(r[k] for r in rounds) for k in rounds[0] if not k.startswith("load") and k != "warm"}
    three_gt = best["infer"] + best["link"] + best["eval"]
    three_raw = three_gt + best["export_gt"]
    one, three, raw = (json.loads((a.work / f).read_text()) for f in ("one_gt.json", "three.json", "one_raw.json"))
    tm = torch_res["metrics"] if torch_res is not None else {}
    equal = one == three == raw
    torch_rel = max(
        (abs(one[k] - tm[k]) / max(abs(tm[k]), 1e-300) for k in ("abs_rel", "sq_rel", "rmse", "a1") if k in tm),
        default=float("nan"),
    )
    if a.skip_torch:
        best["torch_loop"] = float("nan")
    ratios = print_table(a, best, three_gt, three_raw, loads)
    print(
        f"one-command == three-step metrics (JSON equal): {equal}; torch loop vs one-command max relative "
        f"metric difference {torch_rel:.2e} (disparity kept at the network width there)"
    )
    return {
        "frames": a.frames,
        "threads": a.threads,
        "batch": a.batch,
        "repeat": a.repeat,
        "wall_seconds_best": best,
        "three_step_gt_s": three_gt,
        "three_step_raw_s": three_raw,
        "ratios": ratios,
        "load_average_max": max(loads),
        "load_average_mean": sum(loads) / len(loads),
        "rounds": rounds,
        "metrics_one": one,
        "metrics_three": three,
        "metrics_torch": tm,
        "equal": equal,
        "torch_max_rel_diff": torch_rel,
        "generate_s": d.generate_s,
        "machine": {"cpus": os.cpu_count(), "platform": platform.platform()},
    }


def main(argv: list[str] | None = None) -> int:
    a = parse_args(argv)
    d = prepare(a)
    sampler = LoadSampler()
    sampler.start()
    rounds, torch_res = [], None
    for rnd in range(a.repeat):
        r, res = one_round(a, d, rnd)
        rounds.append(r)
        torch_res = res if res is not None else torch_res
    sampler.stop.set()
    result = summarize(a, d, rounds, torch_res, sampler.samples or [os.getloadavg()[0]])
    out_json = a.work.parent / "eval_one_command.json"
    tmp = out_json.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(result, indent=2) + "\n")
    tmp.replace(out_json)
    print(f"wrote {out_json}")
    if not a.keep_data:
        shutil.rmtree(a.work)
    if not result["equal"]:
        sys.exit("one-command and three-step metrics differ")
    return 0


if __name__ == "__main__":
    sys.exit(main())
