"""Helpers of bench/infer/bench.py: the synthetic world, the int8 accuracy delta through
`planedepth infer` + `planedepth eval`, the network's multiply-accumulates and torch matmul rates."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image

REPO = Path(__file__).resolve().parents[2]
PY = sys.executable


def _run(cmd: list[str], env: dict[str, str]) -> str:
    r = subprocess.run(["nice", "-n", "5", *cmd], capture_output=True, text=True, cwd=REPO, env=env)
    if r.returncode != 0:
        sys.exit(f"failed: {' '.join(cmd)}\n{r.stderr[-3000:]}")
    return r.stdout


def synth_world(root: Path, frames: int, env: dict[str, str]) -> Path:
    """A 2-drive synthetic world (drive 1: calibration, drive 2: test), generated once."""
    if not (root / "synth_config.json").exists():
        _run(
            [
                PY,
                "-m",
                "planedepth_train.synth",
                "--out",
                str(root),
                "--drives",
                "2",
                "--test-drives",
                "1",
                "--frames",
                str(frames + 2),
                "--seed",
                "11",
                "--lidar",
                "none",
                "--val-fraction",
                "0",
            ],
            env,
        )
    return root


def conv_macs(model: Path, h: int, w: int) -> float:
    """Multiply-accumulates of the model's Conv nodes for one image of h x w (shape inference)."""
    import onnx
    from onnx import shape_inference

    m = onnx.load(str(model))
    for i in m.graph.input:
        d = i.type.tensor_type.shape.dim
        d[0].dim_value, d[2].dim_value, d[3].dim_value = 1, h, w
    m = shape_inference.infer_shapes(m)
    shapes = {
        v.name: [d.dim_value for d in v.type.tensor_type.shape.dim]
        for v in list(m.graph.value_info) + list(m.graph.output)
    }
    inits = {i.name: list(i.dims) for i in m.graph.initializer}
    return float(
        sum(np.prod(shapes[n.output[0]]) * np.prod(inits[n.input[1]][1:]) for n in m.graph.node if n.op_type == "Conv")
    )


def matmul_rates(threads: int, n: int = 2048, bf16: bool = True) -> dict[str, Any]:
    """torch fp32 and (unless `bf16` is False) bf16 square matmul GFLOP/s (best of 5) on `threads`
    threads. bf16 is very slow on CPUs without AMX / AVX-512 BF16."""
    import torch

    torch.set_num_threads(threads)
    out: dict[str, Any] = {"n": n, "threads": threads, "bf16_gflop_per_s": float("nan")}
    for name, dt in (("fp32", torch.float32), ("bf16", torch.bfloat16))[: 2 if bf16 else 1]:
        a, b = torch.randn(n, n, dtype=dt), torch.randn(n, n, dtype=dt)
        a @ b
        best = min(_timed(lambda a=a, b=b: a @ b) for _ in range(5))
        out[f"{name}_gflop_per_s"] = 2 * n**3 / best / 1e9
    return out


def _timed(f: Any) -> float:
    t0 = time.perf_counter()
    f()
    return time.perf_counter() - t0


def _test_frames(world: Path, n: int) -> list[tuple[str, Path, Path, Path]]:
    """(name, image, GT depth PNG, GT ground PNG) of the test drive's listed left frames."""
    out = []
    for line in (world / "splits" / "test_files.txt").read_text().split("\n")[:n]:
        if not line.strip():
            continue
        folder, frame, _ = line.split()
        f = f"{int(frame):010d}.png"
        base = world / folder
        out.append(
            (
                f"{Path(folder).name}_{f[:-4]}",
                base / "image_02" / "data" / f,
                base / "proj_depth" / "groundtruth" / "image_02" / f,
                base / "ground_mask" / "image_02" / f,
            )
        )
    return out


def _stage_frames(frames: list, out: Path) -> tuple[Path, Path, Path]:
    """(images, depth GT .npy, ground GT) folders of the frames under `out` (a fresh folder)."""
    if out.exists():
        shutil.rmtree(out)
    imgs, gt, gtg = out / "images", out / "gt", out / "gt_ground"
    for d in (imgs, gt, gtg):
        d.mkdir(parents=True)
    for name, img, depth, ground in frames:
        shutil.copy(img, imgs / f"{name}.png")
        shutil.copy(ground, gtg / f"{name}.png")
        with Image.open(depth) as im:
            np.save(gt / f"{name}.npy", np.asarray(im, np.float32) / 256.0)
    return imgs, gt, gtg


def _score(variant: str, m: Path, folders: tuple[Path, Path, Path], out: Path, args: Any, env: dict[str, str]) -> dict:
    """`planedepth infer` then `planedepth eval` (depth and ground) of one model variant."""
    imgs, gt, gtg = folders
    pred = out / f"pred-{variant}"
    infer = ["infer", str(imgs), "--out", str(pred), "--model", str(m), "--outputs", "depth-npy,ground"]
    _run([args.binary, *infer, "--threads", str(args.threads)], env)
    depth_dir = out / f"depth-{variant}"
    depth_dir.mkdir()
    for f in pred.glob("*_depth.npy"):
        f.rename(depth_dir / f.name.replace("_depth.npy", ".npy"))
    mj = out / f"metrics-{variant}.json"
    grounds = ["--pred-ground", str(pred), "--gt-ground", str(gtg)]
    _run([args.binary, "eval", "--gt", str(gt), "--pred", str(depth_dir), *grounds, "--json", str(mj)], env)
    return _metrics(mj)


def accuracy_rows(model: Path, world: Path, out: Path, args: Any, env: dict[str, str]) -> list[dict]:
    """Abs Rel and ground IoU (planedepth eval) of `model` and its int8 quantisation."""
    frames = _test_frames(world, args.accuracy_frames)
    folders = _stage_frames(frames, out)
    int8 = out / f"{model.stem}-int8.onnx"
    calib = ["--world", str(world), "--calib-frames", "8", "--test-frames", str(args.accuracy_frames)]
    _run([PY, "-m", "planedepth_train.quantize", "--model", str(model), "--out", str(int8), *calib], env)
    meta_delta = json.loads(_meta(int8)["planedepth.accuracy_json"])
    rows = []
    for variant, m in (("fp32", model), ("int8", int8)):
        metrics = _score(variant, m, folders, out, args, env)
        rows.append({"model": model.name, "variant": variant, "frames": len(frames), **metrics})
    for r in rows:
        r["abs_rel_delta"] = r["abs_rel"] - rows[0]["abs_rel"]
        r["ground_iou_delta"] = r["ground_iou"] - rows[0]["ground_iou"]
    rows[1]["quantize_own_measure"] = meta_delta
    return rows


def _meta(path: Path) -> dict[str, str]:
    import onnx

    return {p.key: p.value for p in onnx.load(str(path), load_external_data=False).metadata_props}


def _metrics(path: Path) -> dict[str, float]:
    j = json.loads(path.read_text())
    flat = j.get("mean", j) if isinstance(j, dict) else {}
    return {"abs_rel": float(flat["abs_rel"]), "ground_iou": float(flat["ground_iou"])}
