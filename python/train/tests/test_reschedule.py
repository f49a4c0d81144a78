"""A resume with a new step schedule (`milestones=`, `lr_gamma=`): the LR follows the new one."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import torch

from planedepth_train.config import Config
from planedepth_train.logging_utils import read_csv
from planedepth_train.schedule import reschedule, setup_optim
from planedepth_train.train import main
from tests.reference.toy_stereo import write_toy_stereo


def saved_after(epochs: int, cfg: Config) -> tuple[dict, dict]:
    """Optimiser and scheduler states of a run of `cfg` after `epochs` epochs."""
    model = torch.nn.Linear(2, 1)
    opt, sched = setup_optim(model, cfg)
    for _ in range(epochs):
        opt.step()
        sched.step()
    return opt.state_dict(), sched.state_dict()


def restored(
    cfg: Config, states: tuple[dict, dict]
) -> tuple[torch.optim.Optimizer, torch.optim.lr_scheduler.MultiStepLR]:
    opt, sched = setup_optim(torch.nn.Linear(2, 1), cfg)
    opt.load_state_dict(states[0])
    sched.load_state_dict(states[1])
    return opt, sched


def test_new_milestones_take_effect_on_resume() -> None:
    constant = dataclasses.replace(Config.preset("tiny"), lr=2e-4, milestones=())
    states = saved_after(5, constant)
    stepped = dataclasses.replace(constant, milestones=(3, 7, 9))
    opt, sched = restored(stepped, states)
    assert sched.milestones == {} and opt.param_groups[0]["lr"] == 2e-4  # what load_state_dict alone gives
    reschedule(opt, sched, stepped, 5)
    assert opt.param_groups[0]["lr"] == 1e-4  # milestone 3 already passed at epoch 5
    lrs = []
    for _ in range(5):
        opt.step()
        sched.step()
        lrs.append(opt.param_groups[0]["lr"])
    assert lrs == [1e-4, 5e-5, 5e-5, 2.5e-5, 2.5e-5]  # epochs 6..10: halved at 7 and at 9


def test_an_unchanged_schedule_is_left_alone() -> None:
    cfg = dataclasses.replace(Config.preset("tiny"), lr=2e-4, milestones=(2,))
    states = saved_after(4, cfg)
    states[0]["param_groups"][0]["lr"] = 1.2345e-4  # whatever the saved run had stays
    opt, sched = restored(cfg, states)
    reschedule(opt, sched, cfg, 4)
    assert opt.param_groups[0]["lr"] == 1.2345e-4


def test_train_resume_with_milestones_halves_the_lr_at_the_new_milestone(tmp_path: Path) -> None:
    """End to end: 4 steps (1 epoch of 4 pairs) at a constant LR, then `--resume --steps 12
    milestones=2`: epoch 2 (steps 5-8) keeps 2e-4, the LR halves when epoch 2 ends (steps 9-12)."""
    split = write_toy_stereo(tmp_path / "data", n_frames=4, height=48, width=120, disparity=3)
    run = tmp_path / "run"
    torch.set_num_threads(1)
    base = ["--config", "tiny", "--data-root", str(tmp_path / "data"), "--train-split", str(split), "--out", str(run)]
    small = ["width=128", "height=64", "batch_size=2", "log_every=1", "threads=1", "lr=2e-4", "milestones="]
    assert main([*base, "--steps", "4", *small]) == 0
    assert main([*base, "--steps", "12", "--resume", "milestones=2"]) == 0
    lrs = [float(r["lr"]) for r in read_csv(run / "log.csv")]
    assert lrs == [2e-4] * 8 + [1e-4] * 4
