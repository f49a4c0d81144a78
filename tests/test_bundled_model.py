"""CI evaluation of the bundled model (learning-benchmark issue): its metrics on a fixed synthetic
test set must stay within the recorded tolerance of `models/<name>.metrics.json`."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
_spec = importlib.util.spec_from_file_location("bundled_model", HERE / "bundled_model.py")
bm = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(bm)


def test_bundled_model_metrics_match_record(planedepth_bin: Path, tmp_path: Path) -> None:
    path = bm.metrics_path(bm.MODEL)
    assert bm.MODEL.is_file(), f"bundled model {bm.MODEL} missing"
    assert path.is_file(), f"{path} missing: run `.venv/bin/python tests/bundled_model.py --write`"
    recorded = json.loads(path.read_text())["ci_check"]["metrics"]
    measured = bm.measure(bm.MODEL, tmp_path)
    assert set(bm.KEYS) <= set(measured), f"eval JSON lacks {set(bm.KEYS) - set(measured)}"
    bad = bm.compare(measured, recorded)
    assert not bad, "bundled model metrics moved (update the metrics file with the model):\n" + "\n".join(bad)


def test_compare_flags_a_moved_metric() -> None:
    rec = {k: 0.5 for k in bm.KEYS}
    assert bm.compare(dict(rec), rec) == []
    moved = {**rec, "abs_rel": 0.5 + bm.ABS_TOL + bm.REL_TOL * 0.5 + 1e-4}
    assert [line.split(":")[0] for line in bm.compare(moved, rec)] == ["abs_rel"]
    assert bm.compare({k: v for k, v in rec.items() if k != "a1"}, rec)[0].startswith("a1: missing")


@pytest.mark.parametrize("nested", [True, False])
def test_flat_reads_nested_and_top_level_metrics(nested: bool) -> None:
    body = {"abs_rel": 0.1, "ground_iou": 0.9, "n": 3}
    ev = {"metrics": body} if nested else body
    assert bm.flat(ev) == {"abs_rel": 0.1, "ground_iou": 0.9}
