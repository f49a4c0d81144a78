"""CI evaluation of the bundled model: one `planedepth eval --model --baseline-metrics` on a small
fixed synthetic test set, gated against the metrics recorded in `models/<name>.metrics.json`.

  # re-record after changing the bundled model (commit the file with the model):
  .venv/bin/python tests/bundled_model.py --write
  # check (what tests/test_bundled_model.py does; exit 3 when a metric regressed):
  .venv/bin/python tests/bundled_model.py

The test set is generated (`planedepth_train.synth`, deterministic by seed, a seed none of the
training worlds used), so the check needs no data files. The recorded `ci_check.metrics` become a
baseline file (with the set's `n_images`), and each metric may be worse by at most
ABS_TOL + REL_TOL * |recorded| (`--max-regress`).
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
WORLD = [
    "--drives",
    "2",
    "--test-drives",
    "1",
    "--frames",
    "8",
    "--seed",
    "4242",
    "--width",
    "640",
    "--height",
    "192",
    "--lidar",
    "none",
    "--workers",
    "1",
]
KEYS = [
    "abs_rel",
    "sq_rel",
    "rmse",
    "rmse_log",
    "a1",
    "a2",
    "a3",
    "ground_iou",
    "ground_precision",
    "ground_recall",
    "ground_roughness",
]
#: A metric may be worse than recorded by at most ABS_TOL + REL_TOL * |recorded| (ONNX Runtime
#: kernels differ a little between CPUs; an int8-compressed model's dequantised weights do not).
ABS_TOL, REL_TOL = 2e-3, 1e-2


def binary() -> Path:
    return Path(os.environ.get("PLANEDEPTH_BIN", REPO / "target" / "release" / "planedepth"))


def run(cmd: list, cwd: Path | None = None, codes: tuple[int, ...] = (0,)) -> subprocess.CompletedProcess:
    r = subprocess.run([str(c) for c in cmd], cwd=cwd, capture_output=True, text=True)
    if r.returncode not in codes:
        raise RuntimeError(
            f"{' '.join(map(str, cmd))} failed ({r.returncode}):\n{r.stdout[-2000:]}\n{r.stderr[-2000:]}"
        )
    return r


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


def world(work: Path) -> tuple[Path, Path]:
    """Generates the fixed test set; returns (world root, split file)."""
    w = work / "world"
    if not w.exists():
        run([sys.executable, "-m", "planedepth_train.synth", "--out", w, *WORLD])
    return w, w / "splits" / "test_files.txt"


def allowances(recorded: dict[str, float]) -> str:
    """`--max-regress` with each recorded metric's tolerance."""
    return ",".join(f"{k}={ABS_TOL + REL_TOL * abs(recorded[k]):.6g}" for k in KEYS if k in recorded)


def evaluate(
    model: Path, work: Path, baseline: dict[str, float] | None = None, max_regress: str | None = None
) -> tuple[int, dict[str, float], str]:
    """`planedepth eval --model` on the test set (dense GT, true ground masks of the world), gated
    against `baseline` (a metrics dict, given the set's n_images) when given. Returns (exit code:
    0 pass, 3 regression), the measured metrics and the gate report."""
    root, split = world(work)
    js = work / "metrics.json"
    cmd = [
        binary(),
        "eval",
        "--model",
        model,
        "--kitti-root",
        root,
        "--split",
        split,
        "--gt-source",
        "improved",
        "--pred-kind",
        "depth",
        "--gt-ground",
        root,
        "--threads",
        "2",
        "--json",
        js,
    ]
    if baseline is not None:
        n = sum(1 for ln in split.read_text().splitlines() if ln.strip())
        base = work / "baseline.json"
        base.write_text(json.dumps({**baseline, "n_images": n}) + "\n")
        cmd += ["--baseline-metrics", base, "--max-regress", max_regress or allowances(baseline)]
    r = run(cmd, codes=(0, 3))
    report = r.stdout[r.stdout.find("regression gate") :] if baseline is not None else ""
    return r.returncode, flat(json.loads(js.read_text())), report


def measure(model: Path, work: Path) -> dict[str, float]:
    """The metrics of `model` on the test set."""
    return evaluate(model, work)[1]


def metrics_path(model: Path) -> Path:
    return model.with_suffix(".metrics.json")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--model", type=Path, default=MODEL)
    p.add_argument("--write", action="store_true", help="record the metrics into the model's metrics file")
    a = p.parse_args(argv)
    path = metrics_path(a.model)
    doc = json.loads(path.read_text()) if path.is_file() else {}
    if not a.write:
        with tempfile.TemporaryDirectory() as tmp:
            code, _, report = evaluate(a.model, Path(tmp), doc.get("ci_check", {}).get("metrics", {}))
        print(report, end="")
        return code
    with tempfile.TemporaryDirectory() as tmp:
        measured = measure(a.model, Path(tmp))
    doc["ci_check"] = {
        "what": "tests/bundled_model.py: planedepth eval --model on the fixed synthetic test set",
        "synth": WORLD,
        "gt": "dense (export-gt --source improved), Eigen crop, 1e-3..80 m",
        "abs_tol": ABS_TOL,
        "rel_tol": REL_TOL,
        "metrics": {k: round(measured[k], 6) for k in KEYS if k in measured},
    }
    tmp_path = path.with_suffix(".json.tmp")
    tmp_path.write_text(json.dumps(doc, indent=1) + "\n")
    tmp_path.replace(path)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
