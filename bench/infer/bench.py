"""Benchmark: `planedepth infer` (ONNX Runtime + planedepth-core; fp32 and int8 QDQ) vs a
PyTorch-eager script doing the same job (bench/infer/torch_infer.py; fp32, and bf16 autocast +
channels_last) on the same model, images and thread count, interleaved. `int8` keeps the heads'
last convolutions in float (the default of `--quantize int8`); `int8all` quantises them too.

    .venv/bin/python -m bench.infer [--images 64] [--threads 2] [--batch 4]
        [--configs tiny@640x192,paper@640x192,paper@1280x384:16] [--repeat 1]

Per config (`PRESET@WxH[:IMAGES]`) a randomly initialised network is exported at WxH (speed does
not depend on the weights) and quantised to int8 (calibrated on a small synthetic world). Rows:
images/s, ratio vs PyTorch fp32 and vs PyTorch bf16, max/median relative depth difference vs
PyTorch fp32, the Rust per-stage breakdown (`infer --timings`), and the network's achieved
GFLOP/s against measured torch matmul rates. The int8 accuracy delta (Abs Rel, ground IoU vs the
fp32 model) is measured with a trained model (default the bundled models/planedepth-tiny-synth.onnx,
`--accuracy-model`) on a synthetic test drive, through `planedepth infer` + `planedepth eval`.
Writes bench/out/infer/results.json.

An imported official model (docs/official-models.md) is benchmarked with the config name
`official` and its own size, e.g. (fp32 paths only, no accuracy world):

    .venv/bin/python -m bench.infer --official-weights DIR --configs official@1280x384:16 \
        --paths rust-fp32,torch-fp32 --accuracy-frames 0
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

from .accuracy import accuracy_rows, conv_macs, matmul_rates, synth_world

REPO = Path(__file__).resolve().parents[2]
OUT = REPO / "bench" / "out" / "infer"
PY = sys.executable


PATHS = ("rust-fp32", "torch-fp32", "rust-int8", "torch-bf16", "rust-int8all", "torch-fp16")
#: the default paths per device (`--device cuda`: PyTorch CUDA eager fp32 and fp16 autocast as
#: the baselines; the int8 QDQ models are a CPU path)
DEFAULT_PATHS = {
    "cpu": "rust-fp32,torch-fp32,rust-int8,torch-bf16,rust-int8all",
    "cuda": "rust-fp32,torch-fp32,torch-fp16",
}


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
    r = subprocess.run(["nice", "-n", "5", *cmd], capture_output=True, text=True, cwd=REPO, env=env)
    wall = time.perf_counter() - t0
    if r.returncode != 0:
        sys.exit(f"failed: {' '.join(cmd)}\n{r.stderr[-3000:]}")
    return wall, r.stdout, r.stderr


def official_ckpt(w: int, h: int) -> Path:
    """The checkpoint `--official-weights` is also saved as (the PyTorch side loads it)."""
    return OUT / f"official-{w}x{h}.ckpt"


def fp32_model(args, cfg: str, w: int, h: int, env: dict[str, str]) -> Path:
    """The fp32 export of `cfg` at w x h: the official weights (exported again every run: a
    cache could not tell two folders apart) or a seeded random network (cached)."""
    size = ["--width", str(w), "--height", str(h)]
    export = [PY, "-m", "planedepth_train.export"]
    if cfg == "official":
        fp32 = OUT / f"official-{w}x{h}.onnx"
        src = ["--official-weights", args.official_weights, "--save-checkpoint", str(official_ckpt(w, h))]
        run([*export, *src, "--out", str(fp32), *size], env)
        return fp32
    fp32 = OUT / f"{cfg}-random-{w}x{h}.onnx"
    if not fp32.exists():
        run([*export, "--random-init", cfg, "--seed", "0", "--out", str(fp32), *size], env)
    return fp32


def models(args, cfg: str, w: int, h: int, world: Path | None, env: dict[str, str]) -> dict[str, Path]:
    """fp32 export and the int8 QDQ quantisations the paths need (cached under bench/out/infer)."""
    fp32 = fp32_model(args, cfg, w, h, env)
    out = {"fp32": fp32}
    for variant, extra in (("int8", []), ("int8all", ["--quantize-heads"])):
        if f"rust-{variant}" not in args.paths:
            continue
        assert world is not None
        q = OUT / f"{fp32.stem}-{variant}.onnx"
        if cfg == "official" or not q.exists():
            calib = ["--world", str(world), "--calib-frames", "8", "--test-frames", "2", *extra]
            run([PY, "-m", "planedepth_train.quantize", "--model", str(fp32), "--out", str(q), *calib], env)
        out[variant] = q
    return out


def rust_once(args, inputs: Path, model: Path, out: Path, env) -> dict:
    tj = out.with_suffix(".timings.json")
    _, _, err = run(
        [
            args.binary,
            "infer",
            str(inputs),
            "--out",
            str(out),
            "--model",
            str(model),
            "--outputs",
            "depth-npy",
            "--batch",
            str(args.batch),
            "--threads",
            str(args.threads),
            "--device",
            args.device,
            "--overwrite",
            "--timings",
            str(tj),
        ],
        env,
    )
    m = re.search(r"done (\d+),", err)
    t = json.loads(tj.read_text())
    if not m or t["images"] != len(list(inputs.glob("*.png"))):
        sys.exit(f"unexpected planedepth output:\n{err}")
    return t


def torch_once(args, cfg: str, w: int, h: int, inputs: Path, out: Path, half: str, env) -> dict:
    """The PyTorch baseline; `half`: "" (fp32), "bf16" or "fp16" autocast."""
    src = ["--checkpoint", str(official_ckpt(w, h))] if cfg == "official" else ["--random-init", cfg, "--seed", "0"]
    _, so, _ = run(
        [
            PY,
            "-m",
            "bench.infer.torch_infer",
            *src,
            "--inputs",
            str(inputs),
            "--out",
            str(out),
            "--batch",
            str(args.batch),
            "--threads",
            str(args.threads),
            "--width",
            str(w),
            "--height",
            str(h),
            "--device",
            args.device,
            *([f"--{half}"] if half else []),
        ],
        env,
    )
    t = json.loads(so.strip().splitlines()[-1])
    t["images_per_s"] = t["images"] / t["wall_s"]
    return t


def depth_diff(a_dir: Path, ref_dir: Path) -> tuple[float, float]:
    """(max, median) relative depth difference of a_dir vs ref_dir over all pixels."""
    rel = [
        np.abs(np.load(f) - np.load(ref_dir / f.name)) / np.load(ref_dir / f.name)
        for f in sorted(a_dir.glob("*_depth.npy"))
    ]
    allrel = np.concatenate([r.ravel() for r in rel])
    return float(allrel.max()), float(np.median(allrel))


def bench_config(args, spec: str, world: Path, env) -> list[dict]:
    cfg, rest = spec.split("@")
    size, _, n = rest.partition(":")
    w, h = map(int, size.split("x"))
    n_img = int(n) if n else args.images
    inputs = OUT / f"inputs-{n_img}"
    make_inputs(inputs, n_img)
    if cfg == "official" and not args.official_weights:
        sys.exit("config `official` needs --official-weights DIR")
    mods = models(args, cfg, w, h, world, env)
    gmac = conv_macs(mods["fp32"], h, w)
    best: dict[str, dict] = {}
    tag = f"{cfg}-{w}x{h}"
    for _ in range(args.repeat):  # interleaved; the best run of each side counts
        for side in args.paths:
            out = OUT / f"{side}-{tag}"
            if side.startswith("rust"):
                t = rust_once(args, inputs, mods[side[5:]], out, env)
            else:
                t = torch_once(args, cfg, w, h, inputs, out, side.removeprefix("torch-").replace("fp32", ""), env)
            if side not in best or t["images_per_s"] > best[side]["images_per_s"]:
                best[side] = t
    rows = []
    base = best["torch-fp32"]["images_per_s"]
    bf = best["torch-bf16"]["images_per_s"] if "torch-bf16" in best else float("nan")
    fp16 = best["torch-fp16"]["images_per_s"] if "torch-fp16" in best else float("nan")
    for side, t in best.items():
        mx, med = (0.0, 0.0) if side == "torch-fp32" else depth_diff(OUT / f"{side}-{tag}", OUT / f"torch-fp32-{tag}")
        net_s = t["network_wall_s"] if side.startswith("rust") else t["net_s"]
        row = {
            "config": cfg,
            "size": f"{w}x{h}",
            "path": side,
            "images": t["images"],
            "threads": args.threads,
            "batch": args.batch,
            "images_per_s": t["images_per_s"],
            "ratio_vs_torch_fp32": t["images_per_s"] / base,
            "ratio_vs_torch_bf16": t["images_per_s"] / bf,
            "ratio_vs_torch_fp16": t["images_per_s"] / fp16,
            "device": args.device,
            "max_rel_depth_diff_vs_torch_fp32": mx,
            "median_rel_depth_diff_vs_torch_fp32": med,
            "network_gflop": 2 * gmac / 1e9,
            "network_ms_per_image": 1e3 * net_s / t["images"],
            "network_gflop_per_s": 2 * gmac * t["images"] / net_s / 1e9,
        }
        if side.startswith("rust"):
            row["outside_network_share"] = t["outside_network_share"]
            row["stages_ms_per_image"] = {k: v["ms_per_image"] for k, v in t["stages"].items()}
        else:
            row["forward_share"] = t["net_s"] / t["wall_s"]
        rows.append(row)
    return rows


def print_table(rows: list[dict], acc: list[dict], mm: dict) -> None:
    print(
        f"{'config':16} {'path':10} {'img/s':>6} {'x fp32':>6} {'x bf16':>6} {'net ms/img':>10} {'GFLOP/s':>8} "
        f"{'outside':>7} {'max rel':>8} {'med rel':>8}"
    )
    for r in rows:
        out = f"{100 * r['outside_network_share']:6.1f}%" if "outside_network_share" in r else "      -"
        print(
            f"{r['config'] + '@' + r['size']:16} {r['path']:10} {r['images_per_s']:6.2f} "
            f"{r['ratio_vs_torch_fp32']:6.2f} "
            f"{r['ratio_vs_torch_bf16']:6.2f} {r['network_ms_per_image']:10.0f} {r['network_gflop_per_s']:8.1f} {out} "
            f"{r['max_rel_depth_diff_vs_torch_fp32']:8.1e} {r['median_rel_depth_diff_vs_torch_fp32']:8.1e}"
        )
    print("\nRust per-stage thread-ms per image (decode resize batch network compose encode write):")
    for r in rows:
        if "stages_ms_per_image" in r:
            s = r["stages_ms_per_image"]
            print(
                f"  {r['config'] + '@' + r['size']:16} {r['path']:10} "
                + " ".join(
                    f"{k} {s[k]:.0f}" for k in ("decode", "resize", "batch", "network", "compose", "encode", "write")
                )
            )
    if mm:
        print(
            f"\nmatmul {mm['n']}x{mm['n']}, {mm['threads']} threads: fp32 {mm['fp32_gflop_per_s']:.0f} GFLOP/s, "
            f"bf16 {mm['bf16_gflop_per_s']:.0f} GFLOP/s"
        )
    for r in rows:
        if r["device"] == "cuda" and r["path"].startswith("rust"):
            print(
                f"{r['path']} on CUDA: x torch fp32 {r['ratio_vs_torch_fp32']:.2f}, "
                f"x torch fp16 {r['ratio_vs_torch_fp16']:.2f}"
            )
    for a in acc:
        print(
            f"accuracy {a['model']} {a['variant']}: Abs Rel {a['abs_rel']:.5f} (delta {a['abs_rel_delta']:+.5f}), "
            f"ground IoU {a['ground_iou']:.5f} (delta {a['ground_iou_delta']:+.5f}) on {a['frames']} frames"
        )


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--images", type=int, default=64)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--batch", type=int, default=4)
    ap.add_argument("--configs", default="tiny@640x192,paper@640x192,paper@1280x384:16")
    ap.add_argument("--repeat", type=int, default=1, help="interleaved runs per path; the best counts")
    ap.add_argument("--accuracy-model", default=str(REPO / "models" / "planedepth-tiny-synth.onnx"))
    ap.add_argument("--accuracy-frames", type=int, default=16)
    ap.add_argument("--binary", default=str(REPO / "target" / "release" / "planedepth"))
    ap.add_argument(
        "--official-weights",
        default="",
        metavar="DIR",
        help="released PlaneDepth folder (encoder.pth, depth.pth) for the config name `official`",
    )
    ap.add_argument(
        "--paths",
        default=None,
        help=f"comma-separated subset of {','.join(PATHS)} (torch-fp32 is always run: the baseline)",
    )
    ap.add_argument("--device", default="cpu", choices=["cpu", "cuda"], help="where both sides run the network")
    args = ap.parse_args()
    chosen = (args.paths or DEFAULT_PATHS[args.device]).split(",")
    args.paths = [p for p in PATHS if p in chosen or p == "torch-fp32"]
    env = {**os.environ, "OMP_NUM_THREADS": str(args.threads)}
    OUT.mkdir(parents=True, exist_ok=True)
    needs_world = args.accuracy_frames > 0 or any("int8" in p for p in args.paths)
    world = synth_world(OUT / "world", max(args.accuracy_frames, 2), env) if needs_world else None
    load0 = os.getloadavg()
    mm = matmul_rates(args.threads, bf16="torch-bf16" in args.paths) if args.device == "cpu" else {}
    rows = [r for spec in args.configs.split(",") for r in bench_config(args, spec, world, env)]
    acc = (
        accuracy_rows(Path(args.accuracy_model), world, OUT / "accuracy", args, env) if args.accuracy_frames > 0 else []
    )
    load = os.getloadavg()
    print_table(rows, acc, mm)
    print(f"load average (1/5/15 min) at the start {load0}, at the end {load}")
    result = {
        "machine": platform.processor() or platform.machine(),
        "cpus": os.cpu_count(),
        "load_average_start": load0,
        "load_average_end": load,
        "matmul": mm,
        "rows": rows,
        "accuracy": acc,
        "command": " ".join(sys.argv),
    }
    (OUT / "results.json").write_text(json.dumps(result, indent=1) + "\n")
    print(f"wrote {OUT / 'results.json'}")


if __name__ == "__main__":
    main()
