"""CI evaluation of the bundled model: on a fixed synthetic
test set, `planedepth eval --model --baseline-metrics` must find no metric worse than recorded in
`models/<name>.metrics.json` by more than the recorded tolerance (exit 0; 3 = regression)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests import bundled_model as bm


@pytest.fixture(scope="module")
def recorded() -> dict[str, float]:
    path = bm.metrics_path(bm.MODEL)
    assert bm.MODEL.is_file(), f"bundled model {bm.MODEL} missing"
    assert path.is_file(), f"{path} missing: run `.venv/bin/python tests/bundled_model.py --write`"
    rec = json.loads(path.read_text())["ci_check"]["metrics"]
    assert set(bm.KEYS) <= set(rec), f"recorded metrics lack {set(bm.KEYS) - set(rec)}"
    return rec


def test_bundled_model_passes_the_gate(planedepth_bin: Path, tmp_path: Path, recorded: dict[str, float]) -> None:
    code, measured, report = bm.evaluate(bm.MODEL, tmp_path, recorded)
    assert set(bm.KEYS) <= set(measured), f"eval JSON lacks {set(bm.KEYS) - set(measured)}"
    assert code == 0, "bundled model metrics regressed (update the metrics file with the model):\n" + report
    assert f"gate: PASS ({len(bm.KEYS)} gated metrics within their allowance)" in report
    for k in bm.KEYS:  # every gated metric is named with its baseline and value
        assert any(line.split()[:1] == [k] for line in report.splitlines()), (k, report)


def test_the_gate_flags_a_moved_metric(planedepth_bin: Path, tmp_path: Path, recorded: dict[str, float]) -> None:
    """The same run against a baseline whose abs_rel is better than the model by more than the
    tolerance, and whose a1 is worse (an improvement never fails): exit 3 naming abs_rel only."""
    tol = bm.ABS_TOL + bm.REL_TOL * abs(recorded["abs_rel"])
    moved = {**recorded, "abs_rel": recorded["abs_rel"] - 2 * tol - 1e-4, "a1": recorded["a1"] - 0.1}
    code, _, report = bm.evaluate(bm.MODEL, tmp_path, moved)
    assert code == 3, report
    assert "gate: FAIL (1 of" in report and "regressed: abs_rel)" in report
    bad = [ln.split()[0] for ln in report.splitlines() if ln.rstrip().endswith("REGRESSED")]
    assert bad == ["abs_rel"]


def test_allowances_follow_the_recorded_tolerance() -> None:
    rec = {"abs_rel": 0.25, "a1": 0.5}
    assert bm.allowances(rec) == "abs_rel=0.0045,a1=0.007"


@pytest.mark.parametrize("nested", [True, False])
def test_flat_reads_nested_and_top_level_metrics(nested: bool) -> None:
    body = {"abs_rel": 0.1, "ground_iou": 0.9, "n": 3}
    ev = {"metrics": body} if nested else body
    assert bm.flat(ev) == {"abs_rel": 0.1, "ground_iou": 0.9}
