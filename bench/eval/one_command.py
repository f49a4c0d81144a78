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

"gt given" compares one-command with `--gt`, infer + link + eval and the torch loop, all reading
the GT exported once (as the official script reads gt_depths.npz); "from raw" compares
one-command without `--gt` with infer + export-gt + link + eval.

    cargo build --release -p planedepth-cli
    .venv/bin/python bench/eval/one_command.py [--frames 697] [--threads 2] [--repeat 1]

Writes bench/out/eval_one_command.json.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import platform
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
from PIL import Image

REPO = Path(__file__).resolve().parents[2]
PY = sys.executable


def _reference():
    here = REPO / "tests" / "reference"
    name = "planedepth_eval_reference"
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, here / "__init__.py", submodule_search_locations=[str(here)])
        assert spec is not None and spec.loader is not None
        mod = importlib.util.module_from_spec(spec)
        sys.modules[name] = mod
        spec.loader.exec_module(mod)
    from planedepth_eval_reference import fake_kitti, protocol

    return fake_kitti, protocol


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


TORCH_LOOP = r'''
import importlib.util, json, sys, time
from pathlib import Path
import numpy as np, torch
from PIL import Image
here = Path(sys.argv[1])
spec = importlib.util.spec_from_file_location("planedepth_eval_reference", here / "__init__.py",
                                              submodule_search_locations=[str(here)])
mod = importlib.util.module_from_spec(spec)
sys.modules["planedepth_eval_reference"] = mod
spec.loader.exec_module(mod)
from planedepth_eval_reference import protocol
from planedepth_train.config import Config
from planedepth_train.data import resize_image
from planedepth_train.models import build_model
from planedepth_train.predict import composed_disparity, network_heads
from planedepth_train.rectify import full_grid
args = json.loads(sys.argv[2])
torch.set_num_threads(args["threads"])
torch.manual_seed(0)
cfg = Config.preset("tiny")
model = build_model(cfg).eval()
w, h, b = args["width"], args["height"], args["batch"]
cfg.width, cfg.height = w, h
paths, gt_dir = [Path(p) for p in args["images"]], Path(args["gt"])
o = protocol.Options(pred_kind="disparity")
t0 = time.perf_counter()
per, net_s = [], 0.0
with torch.inference_mode():
    for i in range(0, len(paths), b):
        chunk = paths[i:i + b]
        imgs = [np.asarray(Image.open(q).convert("RGB"), dtype=np.float32) / 255.0 for q in chunk]
        x = torch.cat([resize_image(torch.from_numpy(a).permute(2, 0, 1)[None], h, w) for a in imgs])
        grid = full_grid(len(chunk), h, w)
        t1 = time.perf_counter()
        heads = network_heads(model, x, grid)
        net_s += time.perf_counter() - t1
        disp, _ = composed_disparity(cfg, heads, grid)
        for k, d in enumerate(disp[:, 0].numpy()):
            gt = np.load(gt_dir / f"{i + k:06d}.npy")
            per.append(protocol.evaluate_image(gt, d.astype(np.float32), o, f"{i + k:06d}"))
m = {k: float(np.mean([r[k] for r in per])) for k in protocol.METRICS}
m["n_images"] = len(per)
print(json.dumps({"wall_s": time.perf_counter() - t0, "net_s": net_s, "metrics": m}))
'''


def main() -> None:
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
    a = p.parse_args()
    fake_kitti, _ = _reference()
    b, t = str(a.binary), str(a.threads)
    if a.work.exists():
        shutil.rmtree(a.work)
    root = a.work / "kitti"
    t0 = time.perf_counter()
    print(f"generating {a.frames} frames (velodyne + 1242x375 PNG) in {a.work} ...", flush=True)
    split = fake_kitti.write_fake_kitti(root, a.frames, a.points, improved_dir=None)
    lines = [ln.split() for ln in split.read_text().splitlines() if ln.strip()]
    write_images(root, lines)
    model = a.work / "tiny-random-640x192.onnx"
    subprocess.run([PY, "-m", "planedepth_train.export", "--random-init", "tiny", "--seed", "0", "--out", str(model),
                    "--width", "640", "--height", "192"], check=True, capture_output=True)
    gt = a.work / "gt"
    subprocess.run([b, "export-gt", "--kitti-root", str(root), "--split", str(split), "--out", str(gt)], check=True,
                   capture_output=True)
    rel = [Path(f) / "image_02" / "data" / f"{int(fr):010d}.png" for f, fr, _ in lines]
    inputs = a.work / "inputs.txt"
    inputs.write_text("\n".join(str(root / r) for r in rel) + "\n")
    gen_s = time.perf_counter() - t0
    print(f"data ready in {gen_s:.0f} s", flush=True)

    sampler = LoadSampler()
    sampler.start()
    rounds = []
    for rnd in range(a.repeat):
        load0 = os.getloadavg()[0]
        r: dict[str, float] = {}
        one_gt, one_raw = a.work / "one_gt.json", a.work / "one_raw.json"
        common = [b, "eval", "--model", model, "--kitti-root", root, "--split", split, "--threads", t,
                  "--batch", str(a.batch)]

        def one_gt_run() -> None:
            r["one_gt"] = timed([*common, "--gt", gt, "--json", one_gt])

        def three_step_run() -> None:
            for d in (pred, links, gt2):
                if d.exists():
                    shutil.rmtree(d)
            r["infer"] = timed([b, "infer", "--input-list", inputs, "--out", pred, "--model", model, "--outputs",
                                "disp-npy", "--threads", t, "--batch", str(a.batch)])
            r["export_gt"] = timed([b, "export-gt", "--kitti-root", root, "--split", split, "--out", gt2])
            tl = time.perf_counter()
            links.mkdir()
            for i, q in enumerate(rel):  # infer keeps the last path component only for list files
                (links / f"{i:06d}.npy").symlink_to(pred / f"{q.stem}_disp.npy")
            r["link"] = time.perf_counter() - tl
            r["eval"] = timed([b, "eval", "--gt", gt, "--pred", links, "--pred-kind", "disparity", "--json",
                               three_js])

        def one_raw_run() -> None:
            r["one_raw"] = timed([*common, "--json", one_raw])

        pred, links, three_js, gt2 = a.work / "infer", a.work / "links", a.work / "three.json", a.work / "gt2"
        # Every input in the page cache before the round, and the order of the paths reversed
        # in every second round, so that no path pays for a cold cache or always runs first.
        r["warm"] = warm_cache([root, gt])
        order = [one_gt_run, three_step_run, one_raw_run]
        for run_path in order if rnd % 2 == 0 else order[::-1]:
            run_path()
        # PyTorch eager loop.
        torch_res = {"net_s": float("nan"), "metrics": {}}
        if a.skip_torch:
            r["load_start"], r["load_end"] = load0, os.getloadavg()[0]
            rounds.append(r)
            print(f"round {rnd + 1}: " + ", ".join(f"{k} {v:.2f}" for k, v in r.items()), flush=True)
            continue
        spec = {"threads": a.threads, "width": 640, "height": 192, "batch": a.batch, "gt": str(gt),
                "images": [str(root / q) for q in rel]}
        tt = time.perf_counter()
        out = subprocess.run([PY, "-c", TORCH_LOOP, str(REPO / "tests" / "reference"), json.dumps(spec)], capture_output=True,
                             text=True, env={**os.environ, "OMP_NUM_THREADS": t})
        if out.returncode != 0:
            sys.exit(f"torch loop failed:\n{out.stderr[-3000:]}")
        r["torch_loop"] = time.perf_counter() - tt
        torch_res = json.loads(out.stdout.strip().splitlines()[-1])
        r["torch_net"] = torch_res["net_s"]
        r["load_start"], r["load_end"] = load0, os.getloadavg()[0]
        rounds.append(r)
        print(f"round {rnd + 1}: " + ", ".join(f"{k} {v:.2f}" for k, v in r.items()), flush=True)

    sampler.stop.set()
    loads = sampler.samples or [os.getloadavg()[0]]
    best = {k: min(r[k] for r in rounds) for k in rounds[0] if not k.startswith("load") and k != "warm"}
    three_gt = best["infer"] + best["link"] + best["eval"]
    three_raw = three_gt + best["export_gt"]
    one = json.loads((a.work / "one_gt.json").read_text())
    three = json.loads((a.work / "three.json").read_text())
    raw = json.loads((a.work / "one_raw.json").read_text())
    tm = torch_res["metrics"]
    equal = one == three == raw
    torch_rel = max((abs(one[k] - tm[k]) / max(abs(tm[k]), 1e-300) for k in ("abs_rel", "sq_rel", "rmse", "a1")
                     if k in tm), default=float("nan"))
    if a.skip_torch:
        best["torch_loop"] = float("nan")
    load, load_mean = max(loads), sum(loads) / len(loads)
    n = a.frames
    rows = [
        ("one-command, --gt", best["one_gt"]),
        ("infer + link + eval", three_gt),
        ("torch eager loop", best["torch_loop"]),
        ("one-command, from raw", best["one_raw"]),
        ("infer + export-gt + link + eval", three_raw),
    ]
    print(f"\n{n} frames 1242x375, tiny@640x192, {a.threads} threads, batch {a.batch} "
          f"(best of {a.repeat}; 1-min load average during the runs: mean {load_mean:.1f}, max {load:.1f}, "
          f"on {os.cpu_count()} CPUs)")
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
    print(f"one-command == three-step metrics (JSON equal): {equal}; torch loop vs one-command max relative "
          f"metric difference {torch_rel:.2e} (disparity kept at the network width there)")
    result = {"frames": n, "threads": a.threads, "batch": a.batch, "repeat": a.repeat, "wall_seconds_best": best,
              "three_step_gt_s": three_gt, "three_step_raw_s": three_raw, "ratios": ratios, "load_average_max": load, "load_average_mean": load_mean,
              "rounds": rounds, "metrics_one": one, "metrics_three": three, "metrics_torch": tm, "equal": equal,
              "torch_max_rel_diff": torch_rel, "generate_s": gen_s,
              "machine": {"cpus": os.cpu_count(), "platform": platform.platform()}}
    out_json = a.work.parent / "eval_one_command.json"
    tmp = out_json.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(result, indent=2) + "\n")
    tmp.replace(out_json)
    print(f"wrote {out_json}")
    if not a.keep_data:
        shutil.rmtree(a.work)
    if not equal:
        sys.exit("one-command and three-step metrics differ")


if __name__ == "__main__":
    main()
