"""The stages of bench/learn, each one subprocess of the real product (no shortcuts).

world -> train -> export -> `planedepth infer` -> `planedepth export-gt` (velodyne and dense)
-> `planedepth eval` (depth + ground) -> MMP from infer's confidence maps.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from PIL import Image

REPO = Path(__file__).resolve().parents[2]
PY = sys.executable


def planedepth_bin() -> Path:
    exe = REPO / "target" / "release" / "planedepth"
    if not exe.is_file():
        raise SystemExit(f"error: {exe} not found: run `cargo build --release -p planedepth-cli` (or scripts/setup.sh)")
    return exe


def sh(cmd: list[str], cwd: Path | None = None, log: Path | None = None, nice: int = 0, threads: int = 0) -> float:
    """Run `cmd` (stdout/stderr to `log` when given); returns the wall time; raises on failure."""
    t = time.time()
    env = {**os.environ, "PYTHONUNBUFFERED": "1", **({"OMP_NUM_THREADS": str(threads)} if threads else {})}
    full = (["nice", "-n", str(nice)] if nice else []) + [str(c) for c in cmd]
    if log is None:
        subprocess.run(full, check=True, cwd=cwd or REPO, env=env)
    else:
        log.parent.mkdir(parents=True, exist_ok=True)
        with open(log, "w") as f:
            r = subprocess.run(full, cwd=cwd or REPO, env=env, stdout=f, stderr=subprocess.STDOUT)
        if r.returncode != 0:
            tail = log.read_text(errors="replace")[-3000:]
            raise SystemExit(f"error: {' '.join(full)} failed ({r.returncode}); log {log}:\n{tail}")
    return time.time() - t


def make_world(out: Path, drives: int, frames: int, test_drives: int, width: int, height: int, seed: int) -> float:
    """Synthetic KITTI-layout world; the test drives are disjoint from the train drives."""
    if (out / "splits" / "test_files.txt").is_file():
        return 0.0
    return sh(
        [
            PY,
            "-m",
            "planedepth_train.synth",
            "--out",
            out,
            "--drives",
            drives,
            "--frames",
            frames,
            "--test-drives",
            test_drives,
            "--width",
            width,
            "--height",
            height,
            "--seed",
            seed,
            "--lidar",
            "test",
        ],
        log=out.parent / "logs" / "synth.log",
    )


def split_lines(path: Path) -> list[tuple[str, int, str]]:
    rows = []
    for line in path.read_text().splitlines():
        if line.strip():
            folder, frame, side = line.split()
            rows.append((folder, int(frame), side))
    return rows


def test_subset(world: Path, every: int, out: Path) -> Path:
    """Every `every`-th line of the world's test split (fewer, less correlated frames)."""
    lines = [ln for ln in (world / "splits" / "test_files.txt").read_text().splitlines() if ln.strip()]
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(lines[::every]) + "\n")
    return out


def train(
    world: Path,
    run: Path,
    steps: int,
    overrides: list[str],
    extra: list[str],
    nice: int,
    threads: int = 0,
    budget_min: float = 0.0,
) -> float:
    """Stage-1 training of the tiny config (resumes an interrupted run of the same directory)."""
    if (run / "done.json").is_file():
        return float(json.loads((run / "done.json").read_text())["train_s"])
    cmd = [
        PY,
        "-m",
        "planedepth_train.train",
        "--config",
        "tiny",
        "--data-root",
        world,
        "--train-split",
        world / "splits" / "train_files.txt",
        "--out",
        run,
        "--steps",
        steps,
        "--resume",
        *extra,
        *overrides,
        *(["--max-minutes", budget_min] if budget_min else []),
    ]
    wall = sh(cmd, log=run.parent / "logs" / f"train_{run.name}.log", nice=nice, threads=threads)
    stopped = run / "stopped.json"
    reached = int(json.loads(stopped.read_text())["step"]) if stopped.is_file() else steps
    (run / "done.json").write_text(json.dumps({"train_s": wall, "steps": reached}) + "\n")
    return wall


def export(run: Path, onnx: Path) -> float:
    """ONNX export with int8-compressed weights (the bundled model's format); when the int8 graph
    fails the export's own check against torch, the plain fp32 graph (logged)."""
    if onnx.is_file():
        return 0.0
    cmd = [PY, "-m", "planedepth_train.export", "--checkpoint", run / "last.ckpt", "--out", onnx]
    log = onnx.parent / "logs" / f"export_{onnx.stem}.log"
    try:
        return sh([*cmd, "--compress", "int8"], log=log)
    except SystemExit as e:
        print(f"{onnx.name}: int8 weights failed the export check ({str(e).splitlines()[-1]}); fp32", flush=True)
        return sh([*cmd, "--compress", "none"], log=log)


def image_rel(split: Path) -> list[Path]:
    """The split's images, relative to the world root (KITTI raw layout)."""
    return [
        Path(f) / ("image_02" if s == "l" else "image_03") / "data" / f"{fr:010d}.png"
        for f, fr, s in split_lines(split)
    ]


def infer(world: Path, split: Path, onnx: Path, out: Path, threads: int) -> tuple[float, list[Path]]:
    """`planedepth infer` on the split's left images; returns (wall, output stem per split line)."""
    rel = image_rel(split)
    lst = out.parent / f"{out.name}_inputs.txt"
    lst.parent.mkdir(parents=True, exist_ok=True)
    lst.write_text("\n".join(str(r) for r in rel) + "\n")
    wall = sh(
        [
            planedepth_bin(),
            "infer",
            "--input-list",
            lst,
            "--out",
            out,
            "--model",
            onnx,
            "--outputs",
            "depth-npy,disp-npy,ground,confidence,color",
            "--threads",
            threads,
        ],
        cwd=world,
        log=out.parent / "logs" / f"infer_{out.name}.log",
    )
    return wall, [out / r.parent / r.stem for r in rel]


def link_indexed(stems: list[Path], suffix: str, out: Path) -> Path:
    """DIR/NNNNNN<ext> -> the infer output `<stem><suffix>` of split line NNNNNN (eval's names)."""
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    ext = Path(suffix).suffix
    for i, s in enumerate(stems):
        (out / f"{i:06d}{ext}").symlink_to(Path(str(s) + suffix).resolve())
    return out


def true_ground(world: Path, split: Path, out: Path) -> Path:
    """DIR/NNNNNN.png -> the world's true ground mask of split line NNNNNN. A folder that already
    links every line to its mask is kept; otherwise it is built beside `out` and renamed into
    place, so runs that share a work directory never see it half made."""
    links: dict[str, Path] = {}
    for i, (folder, frame, side) in enumerate(split_lines(split)):
        cam = "image_02" if side == "l" else "image_03"
        date = folder.split("/")[0]
        src = world / date / folder.split("/")[-1] / "ground_mask" / cam / f"{frame:010d}.png"
        if not src.is_file():
            src = world / folder / "ground_mask" / cam / f"{frame:010d}.png"
        links[f"{i:06d}.png"] = src.resolve()
    if out.is_dir() and {p.name: p.resolve() for p in out.iterdir()} == links:
        return out
    tmp = out.with_name(f"{out.name}.tmp{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    for name, src in links.items():
        (tmp / name).symlink_to(src)
    if out.exists():
        old = out.with_name(f"{out.name}.old{os.getpid()}")
        try:
            out.rename(old)
            shutil.rmtree(old)
        except FileNotFoundError:  # another run replaced it at the same moment
            pass
    try:
        tmp.rename(out)
    except OSError:  # another run put the same links in place first
        shutil.rmtree(tmp)
    return out


def export_gt(world: Path, split: Path, out: Path, source: str) -> float:
    if out.is_dir() and any(out.iterdir()):
        return 0.0
    cmd = [planedepth_bin(), "export-gt", "--kitti-root", world, "--split", split, "--out", out, "--source", source]
    return sh(cmd, log=out.parent / "logs" / f"export_gt_{source}.log")


def evaluate(gt: Path, pred: Path, pred_ground: Path, gt_ground: Path, js: Path) -> dict:
    """`planedepth eval` (Eigen crop, 1e-3..80 m, no median scaling: stereo is metric)."""
    sh(
        [
            planedepth_bin(),
            "eval",
            "--gt",
            gt,
            "--pred",
            pred,
            "--pred-kind",
            "depth",
            "--crop",
            "eigen",
            "--pred-ground",
            pred_ground,
            "--gt-ground",
            gt_ground,
            "--json",
            js,
            "--per-image",
            js.with_suffix(".csv"),
        ],
        log=js.parent / "logs" / f"eval_{js.stem}.log",
    )
    return json.loads(js.read_text())


def mmp(stems: list[Path]) -> float:
    """Mean over frames and pixels of infer's `confidence` map = max_i w_i (official weights)."""
    vals = [np.asarray(Image.open(str(s) + "_confidence.png"), dtype=np.float64).mean() / 255.0 for s in stems]
    return float(np.mean(vals))
