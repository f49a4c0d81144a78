"""Stage 3 end to end: a short self-distillation run from a stage-1 checkpoint on tiny
images, SIGKILLed and resumed, ends bit-identical to an uninterrupted run; the teacher stays frozen."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import torch

from planedepth_train.checkpoint import load_checkpoint, model_from_checkpoint
from planedepth_train.config import Config
from planedepth_train.distill import distill_objective, freeze, run_teacher
from planedepth_train.logging_utils import read_csv
from planedepth_train.rectify import full_grid
from planedepth_train.train import main
from tests.reference.toy_stereo import write_toy_stereo

KILL_AT_STEP = Path(__file__).with_name("kill_at_step.py")
#: threads=1: the runs compared bit for bit must not pick their thread counts from the machine's
#: load (`threads=0`), which differs between the killed, the resumed and the in-process run.
SMALL = ["width=128", "height=64", "batch_size=2", "n_vertical=9", "n_ground=4", "log_every=1", "threads=1"]


def common(data: Path, split: Path, out: Path) -> list[str]:
    return ["--config", "tiny", "--data-root", str(data), "--train-split", str(split), "--out", str(out)]


def stage3_args(data: Path, split: Path, out: Path, teacher: Path, *extra: str) -> list[str]:
    args = [*common(data, split, out), "--stage", "3", "--steps", "4", *extra]
    if "--resume" not in extra:
        args += ["--teacher", str(teacher), *SMALL, "ckpt_every=2"]
    return args


def run_sub(args: list[str], kill_at: int = 0) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    entry = [str(KILL_AT_STEP), str(kill_at)] if kill_at else ["-m", "planedepth_train.train"]
    return subprocess.run([sys.executable, *entry, *args], capture_output=True, text=True, env=env, timeout=300)


def test_stage3_preset_is_the_papers() -> None:
    c = Config.preset("paper").with_stage(3).validate()
    assert (c.width, c.height, c.batch_size, c.do_crop, c.flip_right) == (1280, 384, 4, False, False)
    assert abs(c.lr - 2e-5) < 1e-12 and c.milestones == (5,) and all(isinstance(m, int) for m in c.milestones)
    assert c.epochs == 10 and c.lambda_sd == 1.0 and c.sd_label == "bilateral"


def test_stage3_runs_resumes_exactly_and_keeps_the_teacher_frozen(tmp_path: Path) -> None:
    torch.set_num_threads(1)
    data = tmp_path / "data"
    split = write_toy_stereo(data, n_frames=4, height=48, width=120, disparity=3)
    assert main([*common(data, split, tmp_path / "s1"), "--steps", "2", *SMALL, "ckpt_every=2"]) == 0
    teacher = tmp_path / "s1" / "last.ckpt"

    killed = run_sub(stage3_args(data, split, tmp_path / "a", teacher), kill_at=3)
    assert killed.returncode == -signal.SIGKILL, killed.stderr[-2000:]
    assert load_checkpoint(tmp_path / "a" / "last.ckpt")["step"] == 2
    resumed = run_sub(stage3_args(data, split, tmp_path / "a", teacher, "--resume"))
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    assert main(stage3_args(data, split, tmp_path / "b", teacher)) == 0

    a, b, t = (load_checkpoint(p) for p in (tmp_path / "a" / "last.ckpt", tmp_path / "b" / "last.ckpt", teacher))
    assert a["step"] == b["step"] == 4 and a["stage"] == b["stage"] == 3
    assert b["config"]["teacher"] == str(teacher) and b["config"]["sd_label"] == "bilateral"
    for k in b["model"]:
        assert torch.equal(a["model"][k], b["model"][k]), k
    assert any(not torch.equal(b["model"][k], t["model"][k]) for k in t["model"])  # the student moved
    rows_a, rows_b = read_csv(tmp_path / "a" / "log.csv"), read_csv(tmp_path / "b" / "log.csv")
    assert [r["step"] for r in rows_a] == ["1", "2", "3", "4"]
    assert [r["total"] for r in rows_a] == [r["total"] for r in rows_b]

    # one objective evaluation by hand: L_sd is |d_hat - d_sd| against the frozen teacher's label
    student, cfg, _ = model_from_checkpoint(teacher)
    frozen = freeze(student)
    student.train()
    img = torch.rand(1, 3, 64, 128)
    batch = {"aug_l": img, "color_l": img, "color_r": img.roll(2, -1), "grid": full_grid(1, 64, 128)}
    cfg.sd_label, cfg.lambda_sd = "bilateral", 1.0
    before = {k: v.clone() for k, v in frozen.state_dict().items()}
    out = distill_objective(student, frozen, batch, cfg)
    out.total.backward()
    label = run_teacher(frozen, cfg, img, batch["grid"]).label("bilateral")
    torch.testing.assert_close(out.terms["sd"], (out.disp - label).abs().mean())
    assert all(p.grad is None for p in frozen.parameters())
    assert any(p.grad is not None for p in student.parameters())
    assert all(torch.equal(before[k], v) for k, v in frozen.state_dict().items())  # BN stats untouched


def test_stage3_without_teacher_is_a_clear_error(tmp_path: Path, capsys) -> None:
    data = tmp_path / "data"
    split = write_toy_stereo(data, n_frames=2, height=48, width=120, disparity=3)
    assert main([*common(data, split, tmp_path / "x"), "--stage", "3", "--steps", "1", *SMALL]) == 2
    assert "--teacher" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
