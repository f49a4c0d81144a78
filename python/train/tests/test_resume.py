"""SIGKILL mid-run, `--resume`: the run ends with the same steps and bit-identical parameters."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import torch

from planedepth_train.checkpoint import load_checkpoint
from planedepth_train.logging_utils import read_csv
from planedepth_train.train import main
from tests.reference.toy_stereo import write_toy_stereo

KILL_AT_STEP = Path(__file__).with_name("kill_at_step.py")


def train_args(data: Path, split: Path, out: Path, *extra: str) -> list[str]:
    args = [
        "--config",
        "tiny",
        "--data-root",
        str(data),
        "--train-split",
        str(split),
        "--val-split",
        str(split),
        "--out",
        str(out),
        "--steps",
        "5",
        *extra,
    ]
    if "--resume" not in extra:
        # threads=1: bit-identical runs need one thread count, not the load-dependent threads=0 rule
        args += ["width=128", "height=64", "batch_size=2", "ckpt_every=2", "log_every=1", "threads=1"]
    return args


def train(data: Path, split: Path, out: Path, *extra: str, kill_at: int = 0) -> subprocess.CompletedProcess[str]:
    entry = [str(KILL_AT_STEP), str(kill_at)] if kill_at else ["-m", "planedepth_train.train"]
    cmd = [sys.executable, *entry, *train_args(data, split, out, *extra)]
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    return subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)


def test_resume_after_sigkill_is_exact(tmp_path: Path) -> None:
    split = write_toy_stereo(tmp_path / "data", n_frames=4, height=48, width=120, disparity=3)
    data = tmp_path / "data"
    killed = train(data, split, tmp_path / "a", kill_at=3)
    assert killed.returncode == -signal.SIGKILL, killed.stderr[-2000:]
    assert load_checkpoint(tmp_path / "a" / "last.ckpt")["step"] == 2  # step 3 was lost
    resumed = train(data, split, tmp_path / "a", "--resume")
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    torch.set_num_threads(1)  # the uninterrupted reference runs in this process
    assert main(train_args(data, split, tmp_path / "b")) == 0
    a, b = load_checkpoint(tmp_path / "a" / "last.ckpt"), load_checkpoint(tmp_path / "b" / "last.ckpt")
    assert a["step"] == b["step"] == 5 and a["epoch"] == b["epoch"] == 1  # 4 pairs, 1 per step
    for k in b["model"]:
        assert torch.equal(a["model"][k], b["model"][k]), k
    sa, sb = a["optimizer"]["state"], b["optimizer"]["state"]
    assert all(torch.equal(sa[i]["exp_avg_sq"], sb[i]["exp_avg_sq"]) for i in sb)
    assert a["scheduler"] == b["scheduler"]
    rows_a, rows_b = read_csv(tmp_path / "a" / "log.csv"), read_csv(tmp_path / "b" / "log.csv")
    assert [r["step"] for r in rows_a] == [r["step"] for r in rows_b] == ["1", "2", "3", "4", "5"]
    assert [r["total"] for r in rows_a] == [r["total"] for r in rows_b]
