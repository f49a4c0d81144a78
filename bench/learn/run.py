"""bench/learn: does PlaneDepth learn? The synthetic benchmark and the paper's ablations.

One command: generate a synthetic KITTI-layout world (train drives + disjoint test drives), train
the `tiny` config for a fixed step budget, export ONNX, run `planedepth infer` on the test split,
export the velodyne GT and the dense GT with `planedepth export-gt`, score both with
`planedepth eval` (depth metrics + ground IoU / precision / recall / roughness against the true
ground masks), and MMP from infer's confidence maps. One table, and JSON.

  # the main run (the method), ~30 min of training on 2 quiet cores:
  python -m bench.learn --work /tmp/learn
  # the paper's ablation tables, each variant with the same (smaller) budget:
  python -m bench.learn --work /tmp/learn --tables planes,loss,rc_npe --steps 300
  # the self-distillation label table: stage 3 from the main run's checkpoint (--teacher)
  python -m bench.learn --work /tmp/learn --tables sd --steps 300

Interrupted runs resume (training uses --resume; finished stages are skipped). Writes
bench/out/learn.json (or --json) and a markdown copy of the tables beside it.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

from . import pictures, pretext, steps
from .report import markdown, table
from .variants import BASE, STAGE3_ARGS, TABLES, VARIANTS, variants_of

REPO = Path(__file__).resolve().parents[2]


def parse(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--work", type=Path, required=True, help="work directory (world, runs, predictions)")
    p.add_argument("--steps", type=int, default=1500, help="optimiser steps per variant (the budget)")
    p.add_argument(
        "--budget-min",
        type=float,
        default=0.0,
        help="wall-clock training budget per variant in minutes (then --steps is the cap)",
    )
    p.add_argument("--tables", default="", help="comma list of ablation tables: " + ",".join(TABLES))
    p.add_argument("--variants", default="", help="comma list of variants (default: op, or the tables')")
    p.add_argument("--drives", type=int, default=10)
    p.add_argument("--frames", type=int, default=60)
    p.add_argument("--test-drives", type=int, default=2)
    p.add_argument("--test-every", type=int, default=2, help="use every k-th test-split line")
    p.add_argument("--seed", type=int, default=0, help="world seed (train seed: the config's)")
    p.add_argument("--threads", type=int, default=os.cpu_count() or 2)
    p.add_argument("--nice", type=int, default=0, help="niceness of the training processes")
    p.add_argument(
        "--train-threads",
        type=int,
        default=0,
        help="torch threads of training (0 = torch default; 1 is faster on a busy machine)",
    )
    p.add_argument(
        "--teacher",
        type=Path,
        default=None,
        help="teacher checkpoint of the stage-3 (sd) variants (default: WORK/runs/op_s900/last.ckpt)",
    )
    p.add_argument(
        "--pretext",
        type=Path,
        default=None,
        help="checkpoint whose encoder starts the init_* variants (default: WORK/runs/sup_sSTEPS/last.ckpt)",
    )
    p.add_argument("--set", nargs="*", default=[], help="extra key=value overrides for every variant")
    p.add_argument("--json", type=Path, default=REPO / "bench" / "out" / "learn.json")
    p.add_argument(
        "--pictures", type=Path, default=None, help="write image | depth | predicted ground | true ground panels here"
    )
    return p.parse_args(argv)


def run_variant(
    a: argparse.Namespace, name: str, world: Path, split: Path, gts: dict[str, Path], gt_ground: Path
) -> dict:
    over, what = VARIANTS[name]
    tag = f"{name}_s{a.steps}"
    run, onnx = a.work / "runs" / tag, a.work / "models" / f"{tag}.onnx"
    onnx.parent.mkdir(parents=True, exist_ok=True)
    extra = [x.replace("{teacher}", str(a.teacher)) for x in STAGE3_ARGS.get(name, [])]
    if extra and not a.teacher.is_file():
        raise SystemExit(f"error: {name} needs the teacher checkpoint {a.teacher} (train the main run first)")
    if any("{pretext}" in o for o in over):
        enc = pretext.write_pretext(a.pretext, a.work / "pretext" / f"{a.pretext.parent.name}_encoder.pt")
        over = [o.replace("{pretext}", str(enc)) for o in over]
    t_train = steps.train(world, run, a.steps, BASE + over + a.set, extra, a.nice, a.train_threads, a.budget_min)
    t_export = steps.export(run, onnx)
    t_infer, stems = steps.infer(world, split, onnx, a.work / "pred" / tag, a.threads)
    depth = steps.link_indexed(stems, "_depth.npy", a.work / "pred" / f"{tag}_depth")
    ground = steps.link_indexed(stems, "_ground.png", a.work / "pred" / f"{tag}_ground")
    res = {
        "what": what,
        "overrides": BASE + over + a.set,
        "cli": extra,
        "steps": a.steps,
        "onnx": str(onnx),
        "onnx_mb": round(onnx.stat().st_size / 2**20, 2),
        "frames": len(stems),
        "times_s": {"train": round(t_train, 1), "export": round(t_export, 1), "infer": round(t_infer, 1)},
        "mmp": steps.mmp(stems),
        "steps_reached": json.loads((run / "done.json").read_text()).get("steps", a.steps),
    }
    if a.pictures is not None:
        images = [world / r for r in steps.image_rel(split)]
        truth = sorted(gt_ground.iterdir())
        picks = [0, len(stems) // 2, len(stems) - 1]
        res["pictures"] = [str(p) for p in pictures.write(a.pictures, name, images, stems, truth, picks)]
    for kind, gt in gts.items():
        res[kind] = steps.evaluate(gt, depth, ground, gt_ground, a.work / "eval" / f"{tag}_{kind}.json")
    log = run / "log.csv"
    if log.is_file():
        rows = log.read_text().splitlines()
        head = rows[0].split(",")
        if "sec_per_step" in head and len(rows) > 1:
            res["sec_per_step"] = float(rows[-1].split(",")[head.index("sec_per_step")] or "nan")
    return res


def main(argv: list[str] | None = None) -> int:
    a = parse(argv)
    a.work.mkdir(parents=True, exist_ok=True)
    if a.teacher is None:
        a.teacher = a.work / "runs" / "op_s900" / "last.ckpt"
    if a.pretext is None:
        a.pretext = a.work / "runs" / f"sup_s{a.steps}" / "last.ckpt"
    tables = [t for t in a.tables.split(",") if t]
    bad = [t for t in tables if t not in TABLES]
    if bad:
        raise SystemExit(f"error: unknown table(s) {bad}; known: {list(TABLES)}")
    names = [v for v in a.variants.split(",") if v] or (variants_of(tables) if tables else ["op"])
    unknown = [v for v in names if v not in VARIANTS]
    if unknown:
        raise SystemExit(f"error: unknown variant(s) {unknown}; known: {list(VARIANTS)}")
    t0 = time.time()
    world = a.work / "world"
    t_world = steps.make_world(world, a.drives, a.frames, a.test_drives, 640, 192, a.seed)
    split = steps.test_subset(world, a.test_every, a.work / "test_split.txt")
    gts = {"velodyne": a.work / "gt" / "velodyne", "dense": a.work / "gt" / "dense"}
    steps.export_gt(world, split, gts["velodyne"], "velodyne")
    steps.export_gt(world, split, gts["dense"], "improved")
    gt_ground = steps.true_ground(world, split, a.work / "gt" / "ground")
    results = {}
    for name in names:
        print(f"== {name}: {VARIANTS[name][1]} ({a.steps} steps)", flush=True)
        results[name] = run_variant(a, name, world, split, gts, gt_ground)
        print(table({name: results[name]}), flush=True)
    out = {
        "bench": "learn",
        "command": " ".join([Path(sys.executable).name, *sys.argv]),
        "steps": a.steps,
        "tables": tables,
        "world": {
            "drives": a.drives,
            "frames": a.frames,
            "test_drives": a.test_drives,
            "test_every": a.test_every,
            "seed": a.seed,
            "size": [640, 192],
            "synth_s": round(t_world, 1),
        },
        "variants": results,
        "wall_s": round(time.time() - t0, 1),
        "host": platform.node(),
        "load_avg": os.getloadavg(),
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
    }
    a.json.parent.mkdir(parents=True, exist_ok=True)
    tmp = a.json.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(out, indent=1) + "\n")
    tmp.replace(a.json)
    md = markdown(results, tables or ["main"])
    a.json.with_suffix(".md").write_text(md)
    print(md)
    print(f"wrote {a.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
