"""bench/distill on a tiny synthetic world (issue 7): the true-occlusion split and the labels
rebuilt with the true masks are wired to the right regions (pixel sets fixed by the formula)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from planedepth_train.synth import SynthConfig, generate
from planedepth_train.train import main

REPO = Path(__file__).resolve().parents[3]
SMALL = ["width=128", "height=64", "batch_size=2", "n_vertical=9", "n_ground=4", "log_every=1", "ckpt_every=2"]


def test_bench_distill_true_band_split(tmp_path: Path) -> None:
    world = tmp_path / "world"
    generate(SynthConfig(out=world, drives=2, frames=4, seed=2, width=192, height=64, lidar="none",
                         test_drives=1, workers=1), progress=False)
    split = world / "splits" / "train_files.txt"
    assert main(["--config", "tiny", "--data-root", str(world), "--train-split", str(split),
                 "--out", str(tmp_path / "s1"), "--steps", "2", *SMALL]) == 0
    out = tmp_path / "distill.json"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    run = subprocess.run([sys.executable, str(REPO / "bench" / "distill" / "run.py"), "--data", str(world),
                          "--ckpt", str(tmp_path / "s1" / "last.ckpt"), "--max-frames", "3", "--json", str(out)],
                         capture_output=True, text=True, env=env, timeout=300)
    assert run.returncode == 0, run.stderr[-2000:]
    assert "hid R obj" in run.stdout and "bilateral_true_masks" in run.stdout
    res = json.loads(out.read_text())
    n_test = len((world / "splits" / "test_files.txt").read_text().split("\n")) - 1
    assert n_test >= 2 and res["frames"] == min(3, n_test)
    frac = res["true_band_fraction"]
    assert 0.0 < frac["hidden_right"] < 0.5 and 0.0 < frac["hidden_mirror"] < 0.5  # borders at least
    by = res["abs_rel_by_true_region"]
    # with true masks: unilateral is d_ff on "hidden R" and d on the rest; bilateral is pp on the rest
    assert by["unilateral_true_masks"]["hidden_right"] == pytest.approx(by["d_ff"]["hidden_right"], abs=1e-6)
    assert by["unilateral_true_masks"]["rest"] == pytest.approx(by["d"]["rest"], abs=1e-6)
    assert by["bilateral_true_masks"]["rest"] == pytest.approx(by["pp"]["rest"], abs=1e-6)
    assert by["bilateral_true_masks"]["hidden_right"] == pytest.approx(by["d_ff"]["hidden_right"], abs=1e-6)
    # the true regions split into the bands beside objects and the image borders
    for side in ("right", "mirror"):
        assert by["d"][f"{side}_border"] is not None and by["d"][f"{side}_objects"] is not None
    for loc in res["mask_localisation"].values():
        assert 0.0 <= loc["precision"] <= 1.0 and 0.0 <= loc["recall"] <= 1.0
