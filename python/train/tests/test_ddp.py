"""`torchrun --nproc_per_node 2` (gloo, CPU) gives the loss of 1 process on the same global batch."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from planedepth_train.logging_utils import read_csv
from planedepth_train.train import main
from tests.reference.toy_stereo import write_toy_stereo


def run(cmd: list[str]) -> None:
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    res = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]


def test_two_cpu_processes_match_one(tmp_path: Path) -> None:
    split = write_toy_stereo(tmp_path / "data", n_frames=4, height=48, width=120, disparity=3)
    args = [
        "-m",
        "planedepth_train.train",
        "--config",
        "tiny",
        "--data-root",
        str(tmp_path / "data"),
        "--train-split",
        str(split),
        "--steps",
        "2",
        "--device",
        "cpu",
        "width=128",
        "height=64",
        "batch_size=4",
        "log_every=1",
    ]
    torch.set_num_threads(1)
    assert main([*args[2:], "--out", str(tmp_path / "one")]) == 0  # 1 process: this one
    run(
        [
            sys.executable,
            "-m",
            "torch.distributed.run",
            "--standalone",
            "--nproc_per_node",
            "2",
            *args,
            "--out",
            str(tmp_path / "two"),
        ]
    )
    one, two = read_csv(tmp_path / "one" / "log.csv"), read_csv(tmp_path / "two" / "log.csv")
    assert [r["step"] for r in one] == [r["step"] for r in two] == ["1", "2"]
    # step 1: same parameters, same global batch, batch statistics synchronised across processes
    assert float(two[0]["total"]) == pytest.approx(float(one[0]["total"]), rel=1e-5)
    assert float(two[0]["mll"]) == pytest.approx(float(one[0]["mll"]), rel=1e-5)
    # step 2: after one DDP step (averaged gradients) the loss still agrees
    assert float(two[1]["total"]) == pytest.approx(float(one[1]["total"]), rel=1e-3)
