"""CI evaluation of the bundled model: `planedepth infer` + `planedepth eval` on a small fixed
synthetic test set, compared with the metrics recorded in `models/<name>.metrics.json`.

  # re-record after changing the bundled model (commit the file with the model):
  .venv/bin/python tests/bundled_model.py --write
  # check (what tests/test_bundled_model.py does):
  .venv/bin/python tests/bundled_model.py

The test set is generated (`planedepth_train.synth`, deterministic by seed, a seed none of the
training worlds used), so the check needs no data files.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
MODEL = REPO / "models" / "planedepth-tiny-synth.onnx"
#: The fixed test set: one drive of the synthetic world, seed 4242, 640x192, dense GT.
WORLD = ["--drives", "2", "--test-drives", "1", "--frames", "8", "--seed", "4242", "--width", "640",
         "--height", "192", "--lidar", "none", "--workers", "1"]
KEYS = ["abs_rel", "sq_rel", "rmse", "rmse_log", "a1", "a2", "a3", "ground_iou", "ground_precision",
        "ground_recall", "ground_roughness"]
#: |measured - recorded| <= ABS_TOL + REL_TOL * |recorded| (ONNX Runtime kernels differ a little
#: between CPUs; an int8-compressed model's dequantised weights do not).
ABS_TOL, REL_TOL = 2e-3, 1e-2


def binary() -> Path:
    return Path(os.environ.get("PLANEDEPTH_BIN", REPO / "target" / "release" / "planedepth"))


def run(cmd: list, cwd: Path | None = None) -> None:
    r = subprocess.run([str(c) for c in cmd], cwd=cwd, capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError(f"{' '.join(map(str, cmd))} failed ({r.returncode}):\n{r.stdout[-2000:]}\n{r.stderr[-2000:]}")


def flat(ev: dict) -> dict[str, float]:
    """The metrics of `planedepth eval --json` (top level or nested objects), by name."""
    out: dict[str, float] = {}
    stack = [ev]
    while stack:
        d = stack.pop()
        for k, v in d.items():
            if isinstance(v, dict):
                stack.append(v)
            elif k in KEYS and isinstance(v, (int, float)):
                out.setdefault(k, float(v))
    return out


def measure(model: Path, work: Path) -> dict[str, float]:
    """Generate the test set, run infer + export-gt + eval; returns the metrics."""
    world = work / "world"
    run([sys.executable, "-m", "planedepth_train.synth", "--out", world, *WORLD])
    split = world / "splits" / "test_files.txt"
    lines = [ln.split() for ln in split.read_text().splitlines() if ln.strip()]
    rel = [Path(f) / "image_02" / "data" / f"{int(fr):010d}.png" for f, fr, _ in lines]
    (work / "inputs.txt").write_text("\n".join(map(str, rel)) + "\n")
    pred = work / "pred"
    run([binary(), "infer", "--input-list", work / "inputs.txt", "--out", pred, "--model", model,
         "--outputs", "depth-npy,ground", "--threads", "2"], cwd=world)
    run([binary(), "export-gt", "--kitti-root", world, "--split", split, "--out", work / "gt",
         "--source", "improved"])
    depth, ground, truth = work / "d", work / "g", work / "t"
    for d in (depth, ground, truth):
        d.mkdir()
    for i, (r, (folder, fr, _)) in enumerate(zip(rel, lines)):
        (depth / f"{i:06d}.npy").symlink_to(pred / r.parent / f"{r.stem}_depth.npy")
        (ground / f"{i:06d}.png").symlink_to(pred / r.parent / f"{r.stem}_ground.png")
        (truth / f"{i:06d}.png").symlink_to(world / folder / "ground_mask" / "image_02" / f"{int(fr):010d}.png")
    js = work / "metrics.json"
    run([binary(), "eval", "--gt", work / "gt", "--pred", depth, "--pred-ground", ground,
         "--gt-ground", truth, "--json", js])
    return flat(json.loads(js.read_text()))


def metrics_path(model: Path) -> Path:
    return model.with_suffix(".metrics.json")


def compare(measured: dict[str, float], recorded: dict[str, float]) -> list[str]:
    """Human-readable lines for every metric out of tolerance (empty = all within)."""
    bad = []
    for k in KEYS:
        if k not in recorded or k not in measured:
            bad.append(f"{k}: missing (recorded {recorded.get(k)}, measured {measured.get(k)})")
            continue
        tol = ABS_TOL + REL_TOL * abs(recorded[k])
        if abs(measured[k] - recorded[k]) > tol:
            bad.append(f"{k}: measured {measured[k]:.5f}, recorded {recorded[k]:.5f} (tolerance {tol:.5f})")
    return bad


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--model", type=Path, default=MODEL)
    p.add_argument("--write", action="store_true", help="record the metrics into the model's metrics file")
    a = p.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        measured = measure(a.model, Path(tmp))
    path = metrics_path(a.model)
    doc = json.loads(path.read_text()) if path.is_file() else {}
    if a.write:
        doc["ci_check"] = {"what": "tests/bundled_model.py: infer + eval on the fixed synthetic test set",
                           "synth": WORLD, "gt": "dense (export-gt --source improved), Eigen crop, 1e-3..80 m",
                           "abs_tol": ABS_TOL, "rel_tol": REL_TOL,
                           "metrics": {k: round(measured[k], 6) for k in KEYS if k in measured}}
        tmp_path = path.with_suffix(".json.tmp")
        tmp_path.write_text(json.dumps(doc, indent=1) + "\n")
        tmp_path.replace(path)
        print(f"wrote {path}")
        return 0
    bad = compare(measured, doc.get("ci_check", {}).get("metrics", {}))
    print("\n".join(bad) or "all metrics within tolerance")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
