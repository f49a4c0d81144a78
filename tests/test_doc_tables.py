"""The measured tables in docs/ are what bench/out/doc_*.json generates (bench/tables.py).

Pure Python, no torch: runs the generator in check mode, and checks that the bundled model's
rows of docs/results.md are the numbers recorded in models/planedepth-tiny-synth.metrics.json.
After a new measurement: edit the JSON, run `python3 bench/tables.py`, commit both.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
TABLES = REPO / "bench" / "tables.py"


def _check() -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, str(TABLES), "--check"], cwd=REPO, capture_output=True, text=True, timeout=60
    )


def test_committed_tables_match_their_json():
    res = _check()
    assert res.returncode == 0, "tables differ from bench/out (run python3 bench/tables.py):\n" + res.stderr


def test_every_measured_table_names_machine_and_command():
    for path in sorted((REPO / "bench" / "out").glob("doc_*.json")):
        for name, table in json.loads(path.read_text())["tables"].items():
            if "caption" in table:
                continue
            assert "machine" in table and "command" in table, f"{path.name}: table {name} names no machine or command"


def test_check_fails_on_an_edited_table(tmp_path: Path):
    """The check is not vacuous: a doc whose table was edited by hand is reported."""
    doc = REPO / "docs" / "performance.md"
    text = doc.read_text()
    m = re.search(r"\| \*\*2\.18\*\* \|", text)
    assert m, "docs/performance.md no longer has the 2.18 cell this test edits"
    (tmp_path / "performance.md").write_text(text[: m.start()] + "| **2.19** |" + text[m.end() :])
    res = subprocess.run(
        [sys.executable, str(TABLES), "--check", "--docs", str(tmp_path)],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert res.returncode == 1 and "infer-speed" in res.stderr, res.stderr


def test_bundled_rows_are_the_metrics_file():
    metrics = json.loads((REPO / "models" / "planedepth-tiny-synth.metrics.json").read_text())["benchmark"]
    table = json.loads((REPO / "bench" / "out" / "doc_learn.json").read_text())["tables"]["learn-results"]
    bundled = [r for r in table["rows"] if "bundled" in str(r.get("run", ""))]
    assert len(bundled) == 1, [r.get("run") for r in table["rows"]]
    row = bundled[0]
    keys = {
        "abs_rel": "abs_rel",
        "sq_rel": "sq_rel",
        "rmse": "rmse",
        "a1": "a1",
        "a2": "a2",
        "a3": "a3",
        "ground_iou": "ground_iou",
        "precision": "ground_precision",
        "recall": "ground_recall",
    }
    for col, key in keys.items():
        assert round(metrics["velodyne"][key], 3) == row[col], (col, metrics["velodyne"][key], row[col])
    assert round(metrics["dense"]["abs_rel"], 3) == row["abs_rel_dense"]
    assert round(metrics["mmp"], 3) == row["mmp"]
