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
  .venv/bin/python -m bench.eval            # writes bench/out/eval/results.json

The one-command path (`eval --model`: network + scoring in one process) against the three-step
path and a PyTorch eager evaluation loop is `python -m bench.eval.one_command` (same fake KITTI
tree plus images).
"""

from __future__ import annotations

import argparse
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

from tests.reference import fake_kitti, protocol
from tests.reference import gt as ref_gt

from . import scripts_like as like

REPO = Path(__file__).resolve().parents[2]


@dataclass
class Config:
    frames: int = 697
    points: int = 120_000
    out: Path = REPO / "bench" / "out" / "eval"
    binary: Path = REPO / "target" / "release" / "planedepth"
    keep_data: bool = False
    repeat: int = 2


def parse_args(argv: list[str] | None = None) -> Config:
    c = Config()
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--frames", type=int, default=c.frames)
    p.add_argument("--points", type=int, default=c.points)
    p.add_argument("--out", type=Path, default=c.out)
    p.add_argument("--binary", type=Path, default=c.binary)
    p.add_argument("--keep-data", action="store_true", help="keep the generated data afterwards")
    p.add_argument("--repeat", type=int, default=c.repeat, help="interleaved rounds (best time is reported)")
    a = p.parse_args(argv)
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

    def __enter__(self) -> Clock:
        self.t, self.c = time.perf_counter(), time.process_time()
        return self

    def __exit__(self, *exc: object) -> None:
        self.wall, self.cpu = time.perf_counter() - self.t, time.process_time() - self.c


Times = tuple[float, float]  # (wall seconds, CPU seconds)


@dataclass
class Data:
    """The generated fake KITTI tree, its split lines and the predictions."""

    root: Path
    split: Path
    lines: list[list[str]]
    pred: Path
    generate_s: float

    def velodyne(self, folder: str, frame: str) -> Path:
        return self.root / folder / "velodyne_points" / "data" / f"{int(frame):010d}.bin"


def generate(cfg: Config) -> Data:
    """A fresh fake KITTI tree and 1280x384 disparity predictions under `cfg.out`."""
    if cfg.out.exists():
        shutil.rmtree(cfg.out)
    root, pred_dir = cfg.out / "kitti", cfg.out / "pred"
    pred_dir.mkdir(parents=True)
    t0 = time.perf_counter()
    print(f"generating {cfg.frames} frames x {cfg.points} points in {cfg.out} ...", flush=True)
    split = fake_kitti.write_fake_kitti(root, cfg.frames, cfg.points, improved_dir=None)
    for i in tqdm(range(cfg.frames), desc="predictions"):
        np.save(pred_dir / f"{i:06d}.npy", fake_kitti.synthetic_prediction(None, 1280, 384, "disparity", seed=i))
    lines = [ln.split() for ln in split.read_text().splitlines()]
    return Data(root, split, lines, pred_dir, time.perf_counter() - t0)


def numpy_round(cfg: Config, d: Data, rnd: int, gt_ref: Path) -> tuple[Clock, Clock, dict]:
    """The numpy reference on the same data, same outputs on disk: (export clock, eval clock, metrics)."""
    o = protocol.Options(pred_kind="disparity")
    with Clock() as ref_export:
        for i, (folder, frame, _) in enumerate(tqdm(d.lines, desc=f"numpy export ({rnd + 1}/{cfg.repeat})")):
            np.save(
                gt_ref / f"{i:06d}.npy",
                ref_gt.generate_depth_map(d.root / folder.split("/")[0], d.velodyne(folder, frame)),
            )
    with Clock() as ref_eval:
        per = []
        for i in tqdm(range(len(d.lines)), desc=f"numpy eval ({rnd + 1}/{cfg.repeat})"):
            g = np.load(gt_ref / f"{i:06d}.npy")
            p = np.load(d.pred / f"{i:06d}.npy")
            per.append(protocol.evaluate_image(g, p, o, f"{i:06d}"))
        ref = {m: float(np.mean([r[m] for r in per])) for m in protocol.METRICS}
        ref["n_images"], ref["n_pixels"] = len(per), int(sum(r["n_pixels"] for r in per))
    return ref_export, ref_eval, ref


def interleaved_rounds(cfg: Config, d: Data, gt_rust: Path, gt_ref: Path) -> tuple[list[dict], dict, dict]:
    """`cfg.repeat` rounds of Rust then numpy: (per-round times, last Rust metrics, last numpy metrics)."""
    js, b = cfg.out / "rust_metrics.json", str(cfg.binary)
    rounds = []
    for rnd in range(cfg.repeat):
        load_start = os.getloadavg()[0]
        if gt_rust.exists():
            shutil.rmtree(gt_rust)
        rust_export = timed(
            [b, "export-gt", "--kitti-root", str(d.root), "--split", str(d.split), "--out", str(gt_rust)]
        )
        rust_eval = timed(
            [b, "eval", "--gt", str(gt_rust), "--pred", str(d.pred), "--pred-kind", "disparity", "--json", str(js)]
        )
        rust = json.loads(js.read_text())
        ref_export, ref_eval, ref = numpy_round(cfg, d, rnd, gt_ref)
        rounds.append(
            {
                "rust_export_gt": rust_export,
                "rust_eval": rust_eval,
                "numpy_export_gt": (ref_export.wall, ref_export.cpu),
                "numpy_eval": (ref_eval.wall, ref_eval.cpu),
                "load_average_start": load_start,
                "load_average_end": os.getloadavg()[0],
            }
        )
    return rounds, rust, ref


def scripts_like_run(cfg: Config, d: Data, gt_rust: Path, gt_ref: Path) -> dict:
    """The same work the way the official scripts do it (bench/eval/scripts_like.py): export
    times, GT maps that differ from ours, and (with OpenCV) the eval times and metrics."""
    gt_like = cfg.out / "gt_scripts"
    gt_like.mkdir()
    with Clock() as like_export:
        for i, (folder, frame, _) in enumerate(tqdm(d.lines, desc="scripts-like export")):
            np.save(
                gt_like / f"{i:06d}.npy",
                like.depth_map_counter_loop(d.root / folder.split("/")[0], d.velodyne(folder, frame)),
            )
    differing, inner = 0, 0  # maps that differ; of those, outside the edge columns
    for i in range(len(d.lines)):
        a, b = np.load(gt_like / f"{i:06d}.npy"), np.load(gt_rust / f"{i:06d}.npy")
        cols = np.nonzero(a != b)[1]
        differing += cols.size > 0
        inner += bool(np.any((cols > 0) & (cols < a.shape[1] - 1)))
    out = {
        "export": (like_export.wall, like_export.cpu),
        "eval": None,
        "metrics": None,
        "opencv": None,
        "differing": differing,
        "inner": inner,
    }
    try:
        import cv2
    except ImportError:
        print("OpenCV not installed: the scripts-like eval timing (cv2.resize) is skipped")
        return out
    o = protocol.Options(pred_kind="disparity")
    with Clock() as like_eval:
        per_cv = []
        for i in tqdm(range(len(d.lines)), desc="scripts-like eval"):
            g = np.load(gt_ref / f"{i:06d}.npy")
            p = np.load(d.pred / f"{i:06d}.npy")
            per_cv.append(like.evaluate_image_cv2(cv2, g, p, o))
    out["metrics"] = {m: float(np.mean([r[m] for r in per_cv])) for m in protocol.METRICS}
    out["eval"], out["opencv"] = (like_eval.wall, like_eval.cpu), cv2.__version__
    return out


def tot(a: Times, b: Times) -> Times:
    return a[0] + b[0], a[1] + b[1]


def print_rows(rows: list[tuple[str, Times, Times]]) -> None:
    for name, r, n in rows:
        print(
            f"{name:<10} {r[0]:>9.2f}s {n[0]:>10.2f}s {n[0] / r[0]:>8.1f}x {r[1]:>8.2f}s {n[1]:>9.2f}s "
            f"{n[1] / r[1]:>9.1f}x"
        )


def report(
    cfg: Config, d: Data, rows: list, like_rows: list, like: dict, rust: dict, ref: dict, check: dict, load: float
) -> None:
    """The console tables and the metric comparison."""
    print(
        f"\n{'stage':<10} {'rust wall':>10} {'numpy wall':>11} {'speed-up':>9} {'rust cpu':>9} {'numpy cpu':>10} "
        f"{'cpu ratio':>10}"
    )
    print_rows(rows)
    print("\nagainst scripts-like numpy (monodepth2 Counter loop; cv2.resize):")
    print_rows(like_rows)
    print(
        f"scripts-like GT maps differing from ours: {like['differing']}/{len(d.lines)} "
        f"(sub2ind; {like['inner']} of them outside the first/last column)"
    )
    if like["metrics"] is not None:
        like_rel = max(
            abs(rust[m] - like["metrics"][m]) / max(abs(like["metrics"][m]), 1e-300) for m in protocol.METRICS
        )
        print(f"scripts-like (cv2 {like['opencv']}) metrics vs ours: max relative difference {like_rel:.3e}")
    print(
        f"(best of {cfg.repeat} interleaved rounds; highest 1-min load average seen: {load:.1f} "
        f"on {os.cpu_count()} CPUs)"
    )
    print("\nmetrics rust : " + "  ".join(f"{m}={rust[m]:.6f}" for m in protocol.METRICS))
    print("metrics numpy: " + "  ".join(f"{m}={ref[m]:.6f}" for m in protocol.METRICS))
    met = "met" if rows[2][2][0] / rows[2][1][0] >= 10 else "NOT met"
    print(
        f"GT maps differing: {check['differing']}/{len(d.lines)}; max relative metric difference: "
        f"{check['max_rel']:.3e}; identical: {check['identical']}; target >= 10x (wall): {met}"
    )


def result_json(
    cfg: Config,
    d: Data,
    rows: list,
    like_rows: list,
    like: dict,
    rounds: list,
    rust: dict,
    ref: dict,
    check: dict,
    load: float,
) -> dict:
    best = {name: r for name, r, _ in rows} | {f"numpy_{name}": n for name, _, n in rows}
    return {
        "frames": cfg.frames,
        "points_per_frame": cfg.points,
        "gt_size": [375, 1242],
        "pred_size": [384, 1280],
        "wall_seconds": {
            "rust_export_gt": best["export-gt"][0],
            "rust_eval": best["eval"][0],
            "numpy_export_gt": best["numpy_export-gt"][0],
            "numpy_eval": best["numpy_eval"][0],
            "generate_data": d.generate_s,
        },
        "cpu_seconds": {
            "rust_export_gt": best["export-gt"][1],
            "rust_eval": best["eval"][1],
            "numpy_export_gt": best["numpy_export-gt"][1],
            "numpy_eval": best["numpy_eval"][1],
        },
        "speedup_wall": {name: n[0] / r[0] for name, r, n in rows},
        "speedup_cpu": {name: n[1] / r[1] for name, r, n in rows},
        "scripts_like": {
            "wall_seconds": {name: n[0] for name, _, n in like_rows},
            "cpu_seconds": {name: n[1] for name, _, n in like_rows},
            "speedup_wall": {name: n[0] / r[0] for name, r, n in like_rows},
            "speedup_cpu": {name: n[1] / r[1] for name, r, n in like_rows},
            "gt_maps_differing": like["differing"],
            "gt_maps_differing_inside_edge_columns": like["inner"],
            "metrics": like["metrics"],
            "opencv": like["opencv"],
        },
        "load_average": load,
        "rounds": rounds,
        "repeat": cfg.repeat,
        "metrics_rust": rust,
        "metrics_numpy": ref,
        "gt_maps_differing": check["differing"],
        "max_relative_metric_difference": check["max_rel"],
        "identical": check["identical"],
        "machine": {"cpus": os.cpu_count(), "platform": platform.platform(), "numpy": np.__version__},
    }


def main(argv: list[str] | None = None) -> int:
    cfg = parse_args(argv)
    d = generate(cfg)
    gt_rust, gt_ref = cfg.out / "gt_rust", cfg.out / "gt_numpy"
    gt_ref.mkdir()
    rounds, rust, ref = interleaved_rounds(cfg, d, gt_rust, gt_ref)
    best = {
        k: (min(r[k][0] for r in rounds), min(r[k][1] for r in rounds))
        for k in ("rust_export_gt", "rust_eval", "numpy_export_gt", "numpy_eval")
    }
    like = scripts_like_run(cfg, d, gt_rust, gt_ref)
    differing = sum(
        not np.array_equal(np.load(gt_rust / f"{i:06d}.npy"), np.load(gt_ref / f"{i:06d}.npy"))
        for i in range(len(d.lines))
    )
    max_rel = max(abs(rust[m] - ref[m]) / max(abs(ref[m]), 1e-300) for m in protocol.METRICS)
    identical = differing == 0 and max_rel < 1e-9 and rust["n_pixels"] == ref["n_pixels"]
    check = {"differing": differing, "max_rel": max_rel, "identical": identical}
    rows = [
        ("export-gt", best["rust_export_gt"], best["numpy_export_gt"]),
        ("eval", best["rust_eval"], best["numpy_eval"]),
    ]
    rows.append(("total", tot(rows[0][1], rows[1][1]), tot(rows[0][2], rows[1][2])))
    like_rows = [("export-gt", best["rust_export_gt"], like["export"])]
    if like["eval"] is not None:
        like_rows.append(("eval", best["rust_eval"], like["eval"]))
        like_rows.append(("total", rows[2][1], tot(like_rows[0][2], like_rows[1][2])))
    load = max(max(r["load_average_start"], r["load_average_end"]) for r in rounds)
    report(cfg, d, rows, like_rows, like, rust, ref, check, load)
    result = result_json(cfg, d, rows, like_rows, like, rounds, rust, ref, check, load)
    (cfg.out.parent / "eval.json").write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {cfg.out.parent / 'eval.json'}")
    if not cfg.keep_data:
        shutil.rmtree(cfg.out)
    if not identical:
        sys.exit("results differ")
    return 0


if __name__ == "__main__":
    sys.exit(main())
