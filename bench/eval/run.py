"""bench/eval: `planedepth export-gt` + `planedepth eval` against the numpy reference protocol
(tests/reference) on the same generated data, same machine, same run.

Generates a fake KITTI tree (default 697 frames at 1242x375 with 120k velodyne points each,
the Eigen test split size) and 1280x384 disparity predictions, then times

  rust:  planedepth export-gt --out GT_DIR  ;  planedepth eval --pred-kind disparity --json
  numpy: generate_depth_map per frame + np.save  ;  np.load + evaluate (same protocol)

prints a table with the speed ratio (target >= 10x), checks that the ground truth is
bit-identical and the metrics agree (relative 1e-9), and writes JSON.

The machine is shared, so the Rust and numpy stages run interleaved `--repeat` times
(default 2) and each stage reports its best (lowest) wall and CPU time over the rounds;
every round is kept in the JSON.

Run from the repository root:
  cargo build --release -p planedepth-cli
  .venv/bin/python bench/eval/run.py            # writes bench/out/eval/results.json

The one-command path (`eval --model`: network + scoring in one process) against the three-step
path and a PyTorch eager evaluation loop is bench/eval/one_command.py (same fake KITTI tree plus
images).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import platform
import resource
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

REPO = Path(__file__).resolve().parents[2]


def _scripts_like():
    spec = importlib.util.spec_from_file_location("planedepth_bench_scripts_like", Path(__file__).with_name("scripts_like.py"))
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _reference():
    here = REPO / "tests" / "reference"
    name = "planedepth_eval_reference"
    spec = importlib.util.spec_from_file_location(name, here / "__init__.py", submodule_search_locations=[str(here)])
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    from planedepth_eval_reference import fake_kitti, gt, protocol

    return fake_kitti, gt, protocol


@dataclass
class Config:
    frames: int = 697
    points: int = 120_000
    out: Path = REPO / "bench" / "out" / "eval"
    binary: Path = REPO / "target" / "release" / "planedepth"
    keep_data: bool = False
    repeat: int = 2


def parse_args() -> Config:
    c = Config()
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--frames", type=int, default=c.frames)
    p.add_argument("--points", type=int, default=c.points)
    p.add_argument("--out", type=Path, default=c.out)
    p.add_argument("--binary", type=Path, default=c.binary)
    p.add_argument("--keep-data", action="store_true", help="keep the generated data afterwards")
    p.add_argument("--repeat", type=int, default=c.repeat, help="interleaved rounds (best time is reported)")
    a = p.parse_args()
    return Config(a.frames, a.points, a.out, a.binary, a.keep_data, max(1, a.repeat))


def _child_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def timed(cmd: list[str]) -> tuple[float, float]:
    """(wall seconds, CPU seconds over all threads) of a command."""
    t, c = time.perf_counter(), _child_cpu()
    r = subprocess.run(cmd, capture_output=True, text=True)
    dt, dc = time.perf_counter() - t, _child_cpu() - c
    if r.returncode != 0:
        sys.exit(f"{' '.join(cmd)} failed:\n{r.stderr}")
    return dt, dc


class Clock:
    """Wall and CPU time of an in-process block."""

    def __enter__(self) -> "Clock":
        self.t, self.c = time.perf_counter(), time.process_time()
        return self

    def __exit__(self, *exc: object) -> None:
        self.wall, self.cpu = time.perf_counter() - self.t, time.process_time() - self.c


def main() -> None:
    cfg = parse_args()
    fake_kitti, ref_gt, protocol = _reference()
    if cfg.out.exists():
        shutil.rmtree(cfg.out)
    root, pred_dir = cfg.out / "kitti", cfg.out / "pred"
    pred_dir.mkdir(parents=True)
    t0 = time.perf_counter()
    print(f"generating {cfg.frames} frames x {cfg.points} points in {cfg.out} ...", flush=True)
    split = fake_kitti.write_fake_kitti(root, cfg.frames, cfg.points, improved_dir=None)
    for i in tqdm(range(cfg.frames), desc="predictions"):
        np.save(pred_dir / f"{i:06d}.npy", fake_kitti.synthetic_prediction(None, 1280, 384, "disparity", seed=i))
    gen_s = time.perf_counter() - t0

    lines = [ln.split() for ln in split.read_text().splitlines()]
    gt_rust, js = cfg.out / "gt_rust", cfg.out / "rust_metrics.json"
    gt_ref = cfg.out / "gt_numpy"
    gt_ref.mkdir()
    b = str(cfg.binary)
    o = protocol.Options(pred_kind="disparity")
    rounds = []
    for rnd in range(cfg.repeat):
        load_start = os.getloadavg()[0]
        # Rust.
        if gt_rust.exists():
            shutil.rmtree(gt_rust)
        rust_export = timed([b, "export-gt", "--kitti-root", str(root), "--split", str(split), "--out", str(gt_rust)])
        rust_eval = timed([b, "eval", "--gt", str(gt_rust), "--pred", str(pred_dir), "--pred-kind", "disparity",
                           "--json", str(js)])
        rust = json.loads(js.read_text())

        # Numpy reference, same data, same outputs on disk.
        with Clock() as ref_export:
            for i, (folder, frame, _) in enumerate(tqdm(lines, desc=f"numpy export ({rnd + 1}/{cfg.repeat})")):
                velo = root / folder / "velodyne_points" / "data" / f"{int(frame):010d}.bin"
                np.save(gt_ref / f"{i:06d}.npy", ref_gt.generate_depth_map(root / folder.split("/")[0], velo))
        with Clock() as ref_eval:
            per = []
            for i in tqdm(range(len(lines)), desc=f"numpy eval ({rnd + 1}/{cfg.repeat})"):
                g = np.load(gt_ref / f"{i:06d}.npy")
                p = np.load(pred_dir / f"{i:06d}.npy")
                per.append(protocol.evaluate_image(g, p, o, f"{i:06d}"))
            ref = {m: float(np.mean([r[m] for r in per])) for m in protocol.METRICS}
            ref["n_images"], ref["n_pixels"] = len(per), int(sum(r["n_pixels"] for r in per))
        rounds.append({
            "rust_export_gt": rust_export, "rust_eval": rust_eval,
            "numpy_export_gt": (ref_export.wall, ref_export.cpu), "numpy_eval": (ref_eval.wall, ref_eval.cpu),
            "load_average_start": load_start, "load_average_end": os.getloadavg()[0],
        })
    best = {k: (min(r[k][0] for r in rounds), min(r[k][1] for r in rounds))
            for k in ("rust_export_gt", "rust_eval", "numpy_export_gt", "numpy_eval")}
    rust_export, rust_eval = best["rust_export_gt"], best["rust_eval"]
    ref_export, ref_eval = Clock(), Clock()
    ref_export.wall, ref_export.cpu = best["numpy_export_gt"]
    ref_eval.wall, ref_eval.cpu = best["numpy_eval"]

    # The same work the way the official scripts do it (bench/eval/scripts_like.py).
    like = _scripts_like()
    gt_like = cfg.out / "gt_scripts"
    gt_like.mkdir()
    with Clock() as like_export:
        for i, (folder, frame, _) in enumerate(tqdm(lines, desc="scripts-like export")):
            velo = root / folder / "velodyne_points" / "data" / f"{int(frame):010d}.bin"
            np.save(gt_like / f"{i:06d}.npy", like.depth_map_counter_loop(root / folder.split("/")[0], velo))
    like_differing, like_inner = 0, 0  # maps that differ; of those, outside the edge columns
    for i in range(len(lines)):
        a, b = np.load(gt_like / f"{i:06d}.npy"), np.load(gt_rust / f"{i:06d}.npy")
        cols = np.nonzero(a != b)[1]
        like_differing += cols.size > 0
        like_inner += bool(np.any((cols > 0) & (cols < a.shape[1] - 1)))
    like_eval, like_metrics = None, None
    try:
        import cv2  # noqa: PLC0415
    except ImportError:
        cv2 = None
        print("OpenCV not installed: the scripts-like eval timing (cv2.resize) is skipped")
    if cv2 is not None:
        with Clock() as like_eval:
            per_cv = []
            for i in tqdm(range(len(lines)), desc="scripts-like eval"):
                g = np.load(gt_ref / f"{i:06d}.npy")
                p = np.load(pred_dir / f"{i:06d}.npy")
                per_cv.append(like.evaluate_image_cv2(cv2, g, p, o))
            like_metrics = {m: float(np.mean([r[m] for r in per_cv])) for m in protocol.METRICS}

    differing = sum(
        not np.array_equal(np.load(gt_rust / f"{i:06d}.npy"), np.load(gt_ref / f"{i:06d}.npy"))
        for i in range(len(lines))
    )
    max_rel = max(abs(rust[m] - ref[m]) / max(abs(ref[m]), 1e-300) for m in protocol.METRICS)
    identical = differing == 0 and max_rel < 1e-9 and rust["n_pixels"] == ref["n_pixels"]

    tot = lambda a, b: (a[0] + b[0], a[1] + b[1])  # noqa: E731
    rows = [
        ("export-gt", rust_export, (ref_export.wall, ref_export.cpu)),
        ("eval", rust_eval, (ref_eval.wall, ref_eval.cpu)),
    ]
    rows.append(("total", tot(rows[0][1], rows[1][1]), tot(rows[0][2], rows[1][2])))
    load = max(max(r["load_average_start"], r["load_average_end"]) for r in rounds)
    print(f"\n{'stage':<10} {'rust wall':>10} {'numpy wall':>11} {'speed-up':>9} {'rust cpu':>9} {'numpy cpu':>10} {'cpu ratio':>10}")
    for name, r, n in rows:
        print(f"{name:<10} {r[0]:>9.2f}s {n[0]:>10.2f}s {n[0] / r[0]:>8.1f}x {r[1]:>8.2f}s {n[1]:>9.2f}s {n[1] / r[1]:>9.1f}x")
    like_rows = [("export-gt", rust_export, (like_export.wall, like_export.cpu))]
    if like_eval is not None:
        like_rows.append(("eval", rust_eval, (like_eval.wall, like_eval.cpu)))
        like_rows.append(("total", rows[2][1], tot(like_rows[0][2], like_rows[1][2])))
    print("\nagainst scripts-like numpy (monodepth2 Counter loop; cv2.resize):")
    for name, r, n in like_rows:
        print(f"{name:<10} {r[0]:>9.2f}s {n[0]:>10.2f}s {n[0] / r[0]:>8.1f}x {r[1]:>8.2f}s {n[1]:>9.2f}s {n[1] / r[1]:>9.1f}x")
    print(f"scripts-like GT maps differing from ours: {like_differing}/{len(lines)} "
          f"(sub2ind; {like_inner} of them outside the first/last column)")
    if like_metrics is not None:
        like_rel = max(abs(rust[m] - like_metrics[m]) / max(abs(like_metrics[m]), 1e-300) for m in protocol.METRICS)
        print(f"scripts-like (cv2 {cv2.__version__}) metrics vs ours: max relative difference {like_rel:.3e}")
    print(f"(best of {cfg.repeat} interleaved rounds; highest 1-min load average seen: {load:.1f} "
          f"on {os.cpu_count()} CPUs)")
    print(f"\nmetrics rust : " + "  ".join(f"{m}={rust[m]:.6f}" for m in protocol.METRICS))
    print(f"metrics numpy: " + "  ".join(f"{m}={ref[m]:.6f}" for m in protocol.METRICS))
    print(f"GT maps differing: {differing}/{len(lines)}; max relative metric difference: {max_rel:.3e}; "
          f"identical: {identical}; target >= 10x (wall): {'met' if rows[2][2][0] / rows[2][1][0] >= 10 else 'NOT met'}")
    result = {
        "frames": cfg.frames, "points_per_frame": cfg.points, "gt_size": [375, 1242], "pred_size": [384, 1280],
        "wall_seconds": {"rust_export_gt": rust_export[0], "rust_eval": rust_eval[0],
                         "numpy_export_gt": ref_export.wall, "numpy_eval": ref_eval.wall, "generate_data": gen_s},
        "cpu_seconds": {"rust_export_gt": rust_export[1], "rust_eval": rust_eval[1],
                        "numpy_export_gt": ref_export.cpu, "numpy_eval": ref_eval.cpu},
        "speedup_wall": {name: n[0] / r[0] for name, r, n in rows},
        "speedup_cpu": {name: n[1] / r[1] for name, r, n in rows},
        "scripts_like": {
            "wall_seconds": {name: n[0] for name, _, n in like_rows},
            "cpu_seconds": {name: n[1] for name, _, n in like_rows},
            "speedup_wall": {name: n[0] / r[0] for name, r, n in like_rows},
            "speedup_cpu": {name: n[1] / r[1] for name, r, n in like_rows},
            "gt_maps_differing": like_differing,
            "gt_maps_differing_inside_edge_columns": like_inner,
            "metrics": like_metrics,
            "opencv": None if cv2 is None else cv2.__version__,
        },
        "load_average": load,
        "rounds": rounds,
        "repeat": cfg.repeat,
        "metrics_rust": rust, "metrics_numpy": ref,
        "gt_maps_differing": differing, "max_relative_metric_difference": max_rel, "identical": identical,
        "machine": {"cpus": os.cpu_count(), "platform": platform.platform(), "numpy": np.__version__},
    }
    (cfg.out.parent / "eval.json").write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {cfg.out.parent / 'eval.json'}")
    if not cfg.keep_data:
        shutil.rmtree(cfg.out)
    if not identical:
        sys.exit("results differ")


if __name__ == "__main__":
    main()
