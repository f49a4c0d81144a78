"""Benchmark: the synthetic KITTI-layout world generator (`python -m planedepth_train.synth`).

    .venv/bin/python -m bench.synth [--frames 200] [--workers 2] [--width 1242 --height 375]
                                        [--lidar all] [--png-level 1] [--inproc 6]
                                        [--baseline-rev REV --ab 10]

Two measurements, both at the given resolution with default scene options:

- `generate`: the real command path (process pool, all files written) on `--frames` frames
  (2 drives) into a temporary folder; wall time and CPU time (user + sys of this process and
  of the reaped workers).
- `in-process`: `Renderer.write` on `--inproc` consecutive frames of one drive in this
  process, timed with time.process_time(), plus where that CPU time goes (render of both
  views, lidar, tone mapping, PNG encoding).

- `A/B` (with --baseline-rev): the generator of an older git revision and this one, in this
  process, frame by frame interleaved (both see the same load: their CPU ratio is robust).
  The old revision's `synth` package is imported from `git archive`; one from before the
  compiled core (numpy only, e.g. a61c06f) runs as it was, a later one uses the compiled
  core installed now (`planedepth_synth`), so compare only revisions whose core API matches.

The machine may be shared, so CPU-seconds per frame is the number to compare; the projection
for 2,000 frames on two idle cores is 2,000 x CPU-s/frame / 2. The load average is recorded.
Prints a table and writes bench/out/synth.json.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import platform
import re
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
OUT = REPO / "bench" / "out" / "synth.json"


def cpu_now() -> float:
    """User + system CPU seconds of this process and of its reaped children."""
    s, c = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return s.ru_utime + s.ru_stime + c.ru_utime + c.ru_stime


def run_generate(args: argparse.Namespace, root: Path) -> dict:
    """Time the generator's own command path (pool of workers, all files written)."""
    from planedepth_train.synth import SynthConfig, generate

    per_drive = max(3, args.frames // 2)
    cfg = SynthConfig(
        out=root / "gen",
        drives=2,
        frames=per_drive,
        width=args.width,
        height=args.height,
        lidar=args.lidar,
        workers=args.workers,
        png_level=args.png_level,
    )
    load0 = os.getloadavg()
    c0, w0 = cpu_now(), time.perf_counter()
    generate(cfg, progress=False)
    wall, cpu = time.perf_counter() - w0, cpu_now() - c0
    n = cfg.drives * cfg.frames
    size = sum(f.stat().st_size for f in (root / "gen").rglob("*") if f.is_file())
    return {
        "run": f"generate, {args.workers} workers",
        "frames": n,
        "wall_s": wall,
        "cpu_s": cpu,
        "frames_per_s": n / wall,
        "cpu_s_per_frame": cpu / n,
        "mb_per_frame": size / n / 1e6,
        "load_before": load0,
        "load_after": os.getloadavg(),
    }


def run_inproc(args: argparse.Namespace, root: Path) -> dict:
    """Time Renderer.write in this process and split its CPU time into stages."""
    from planedepth_train.synth import Renderer, SynthConfig, kitti_writer, world

    cfg = SynthConfig(
        out=root / "inproc",
        drives=5,
        frames=max(3, args.inproc + 2),
        width=args.width,
        height=args.height,
        lidar=args.lidar,
        png_level=args.png_level,
    )
    stages: dict[str, float] = {}

    def timed(mod, name: str, label: str) -> None:
        f = getattr(mod, name, None)
        if f is None:  # an older generator without this stage function
            return

        def g(*a, **k):
            t0 = time.process_time()
            try:
                return f(*a, **k)
            finally:
                stages[label] = stages.get(label, 0.0) + time.process_time() - t0

        setattr(mod, name, g)

    timed(world, "render_view", "ray cast + shade (2 views)")
    timed(world, "scan", "lidar")
    timed(world, "to_uint8", "tone map + noise")
    timed(kitti_writer, "encode_png", "PNG encoding (8 files)")
    r = Renderer(cfg)
    r.write(1, 0)  # warm-up: scene, noise tables
    stages.clear()
    load0 = os.getloadavg()
    c0, w0 = time.process_time(), time.perf_counter()
    for i in range(args.inproc):  # consecutive frames of one drive, as a worker of `generate` renders them
        r.write(1, 1 + i)
    cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    n = args.inproc
    stages["other (scene, depth/mask arrays, file writes)"] = cpu - sum(stages.values())
    return {
        "run": "in-process",
        "frames": n,
        "wall_s": wall,
        "cpu_s": cpu,
        "frames_per_s": n / wall,
        "cpu_s_per_frame": cpu / n,
        "stages_cpu_s_per_frame": {k: v / n for k, v in stages.items()},
        "load_before": load0,
        "load_after": os.getloadavg(),
    }


def load_revision(rev: str, root: Path):
    """The synth package of git revision `rev` of this repository, imported under another name
    (it only uses relative imports); raises SystemExit naming the revision if git cannot."""
    name = "synth_rev_" + re.sub(r"[^0-9A-Za-z]", "_", rev)
    dest = root / "rev"
    dest.mkdir(parents=True, exist_ok=True)
    sub = "python/train/planedepth_train/synth"
    try:
        tar = subprocess.run(["git", "-C", str(REPO), "archive", rev, sub], check=True, capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", str(dest)], input=tar, check=True, capture_output=True)
    except (subprocess.CalledProcessError, OSError) as e:
        err = getattr(e, "stderr", b"") or b""
        why = err.decode(errors="replace").strip() or e
        raise SystemExit(f"--baseline-rev {rev}: cannot extract {sub}: {why}") from e
    (dest / sub).rename(dest / name)
    init = dest / name / "__init__.py"
    spec = importlib.util.spec_from_file_location(name, init, submodule_search_locations=[str(init.parent)])
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # its relative imports resolve under this name
    spec.loader.exec_module(module)
    return module


def run_ab(args: argparse.Namespace, root: Path) -> dict:
    """Frame-by-frame interleaved CPU time of the generator at --baseline-rev and of this one,
    in this process (both see the same load, so their ratio is robust on a shared machine)."""
    import planedepth_train.synth as cur

    mods = {"baseline": load_revision(args.baseline_rev, root), "now": cur}
    rend = {}
    for k, m in mods.items():
        cfg = m.SynthConfig(
            out=root / f"ab_{k}",
            drives=5,
            frames=args.ab + 2,
            width=args.width,
            height=args.height,
            lidar=args.lidar,
            png_level=args.png_level,
        )
        rend[k] = m.Renderer(cfg)
        rend[k].write(1, 0)  # warm-up: scene, noise tables
    cpu = {k: [] for k in mods}
    load0 = os.getloadavg()
    for i in range(args.ab):
        for k in ("baseline", "now") if i % 2 == 0 else ("now", "baseline"):
            c0 = time.process_time()
            rend[k].write(1, 1 + i)
            cpu[k].append(time.process_time() - c0)
    per = {k: sum(v) / len(v) for k, v in cpu.items()}
    return {
        "run": f"A/B in-process vs {args.baseline_rev}",
        "frames": args.ab,
        "baseline_rev": args.baseline_rev,
        "cpu_s_per_frame_baseline": per["baseline"],
        "cpu_s_per_frame_now": per["now"],
        "cpu_ratio_now_over_baseline": per["now"] / per["baseline"],
        "cpu_s_per_frame_baseline_min": min(cpu["baseline"]),
        "cpu_s_per_frame_now_min": min(cpu["now"]),
        "load_before": load0,
        "load_after": os.getloadavg(),
    }


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m bench.synth", description=__doc__.split("\n")[0])
    p.add_argument("--frames", type=int, default=200, help="frames for the generate run (2 drives)")
    p.add_argument("--workers", type=int, default=2, help="worker processes of the generate run")
    p.add_argument("--width", type=int, default=1242)
    p.add_argument("--height", type=int, default=375)
    p.add_argument("--lidar", default="all", choices=["all", "test", "none"])
    p.add_argument("--png-level", type=int, default=1, help="generator --png-level (0 = store, fastest)")
    p.add_argument("--inproc", type=int, default=6, help="frames of the in-process run (0 = skip)")
    p.add_argument(
        "--baseline-rev",
        default=None,
        help="git revision of an older generator to compare with, frames interleaved in-process",
    )
    p.add_argument("--ab", type=int, default=10, help="frames of each generator in the --baseline-rev comparison")
    p.add_argument("--json", type=Path, default=OUT, help="where to write the results")
    a = p.parse_args(argv)
    if a.frames < 6 or a.workers < 1 or a.inproc < 0 or a.ab < 1:
        p.error("need --frames >= 6, --workers >= 1, --inproc >= 0, --ab >= 1")
    return a


def print_report(a: argparse.Namespace, rows: list[dict], ab: dict | None) -> None:
    """The table of the runs (adding the 2000-frame projections to each row), the in-process
    stages and the A/B line."""
    print(f"synth generator, {a.width}x{a.height}, --lidar {a.lidar}, --png-level {a.png_level}, {os.cpu_count()} CPUs")
    print(
        f"{'run':24s} {'frames':>6s} {'wall s':>7s} {'CPU s':>7s} {'frames/s':>8s} {'CPU s/fr':>8s} "
        f"{'2000 fr, 2 idle cores':>22s} {'2000 fr at this wall rate':>26s} {'load (1 min)':>13s}"
    )
    for r in rows:
        proj = 2000 * r["cpu_s_per_frame"] / 2
        r["projected_2000_frames_2_idle_cores_s"] = proj
        r["projected_2000_frames_at_measured_wall_rate_s"] = 2000 / r["frames_per_s"]
        print(
            f"{r['run']:24s} {r['frames']:6d} {r['wall_s']:7.1f} {r['cpu_s']:7.1f} {r['frames_per_s']:8.2f} "
            f"{r['cpu_s_per_frame']:8.3f} {proj / 60:18.1f} min {2000 / r['frames_per_s'] / 60:22.1f} min "
            f"{r['load_before'][0]:5.1f}->{r['load_after'][0]:4.1f}"
        )
    if a.inproc:
        print("in-process CPU per frame by stage:")
        for k, v in rows[1]["stages_cpu_s_per_frame"].items():
            print(f"  {k:48s} {v * 1000:7.1f} ms")
    if ab:
        print(
            f"A/B, {ab['frames']} frames each, interleaved in-process: {ab['baseline_rev']} "
            f"{ab['cpu_s_per_frame_baseline']:.3f} CPU s/frame (min {ab['cpu_s_per_frame_baseline_min']:.3f}), "
            f"now {ab['cpu_s_per_frame_now']:.3f} (min {ab['cpu_s_per_frame_now_min']:.3f}): "
            f"ratio {ab['cpu_ratio_now_over_baseline']:.3f}, load {ab['load_before'][0]:.1f}->{ab['load_after'][0]:.1f}"
        )


def main(argv: list[str] | None = None) -> int:
    """CLI entry point."""
    a = parse_args(argv)
    root = Path(tempfile.mkdtemp(prefix="synth_bench_"))
    try:
        ab = run_ab(a, root) if a.baseline_rev else None
        rows = [run_generate(a, root)]
        if a.inproc:
            rows.append(run_inproc(a, root))
    finally:
        shutil.rmtree(root, ignore_errors=True)
    print_report(a, rows, ab)
    out = {
        "width": a.width,
        "height": a.height,
        "lidar": a.lidar,
        "png_level": a.png_level,
        "cpus": os.cpu_count(),
        "python": sys.version.split()[0],
        "machine": platform.machine(),
        "runs": rows,
        "ab": ab,
        "time": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    a.json.parent.mkdir(parents=True, exist_ok=True)
    a.json.write_text(json.dumps(out, indent=1))
    print(f"wrote {a.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
