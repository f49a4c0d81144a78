"""Label scoring (bench/distill/labels.py, driven by `python -m bench.distill`): on a tiny
synthetic world the true-occlusion split and the labels rebuilt with the true masks are wired to
the right regions (pixel sets fixed by the formula); the receptive-field offset is exact on a
network that looks 3 px to the right; the picture panel's layout and tints."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from PIL import Image

from bench.distill.labels import look_offset
from bench.distill.picture import panel
from planedepth_train.config import Config
from planedepth_train.synth import SynthConfig, generate
from planedepth_train.train import main

REPO = Path(__file__).resolve().parents[3]
SMALL = ["width=128", "height=64", "batch_size=2", "n_vertical=9", "n_ground=4", "log_every=1", "ckpt_every=2"]


def test_bench_distill_true_band_split(tmp_path: Path) -> None:
    world = tmp_path / "world"
    generate(
        SynthConfig(
            out=world, drives=2, frames=4, seed=2, width=192, height=64, lidar="none", test_drives=1, workers=1
        ),
        progress=False,
    )
    split = world / "splits" / "train_files.txt"
    assert (
        main(
            [
                "--config",
                "tiny",
                "--data-root",
                str(world),
                "--train-split",
                str(split),
                "--out",
                str(tmp_path / "s1"),
                "--steps",
                "2",
                *SMALL,
            ]
        )
        == 0
    )
    out = tmp_path / "distill.json"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "bench.distill",
            "--data",
            str(world),
            "--ckpt",
            str(tmp_path / "s1" / "last.ckpt"),
            "--max-frames",
            "3",
            "--json",
            str(out),
            "--picture",
            str(tmp_path / "pic.png"),
            "--picture-frame",
            "1",
        ],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
        cwd=REPO,
    )
    assert run.returncode == 0, run.stderr[-2000:]
    assert "hid R obj" in run.stdout and "bilateral_true_masks" in run.stdout
    res = json.loads(out.read_text())
    with Image.open(tmp_path / "pic.png") as pic:  # 2 x 3 tiles of the 192x64 GT, scaled by 0.5
        assert pic.size == ((2 * 192 + 4) // 2, (3 * 64 + 8) // 2)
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
    assert res["look_offset_px"]["frames"] == min(3, n_test)
    for loc in res["mask_localisation"].values():
        assert 0.0 <= loc["precision"] <= 1.0 and 0.0 <= loc["recall"] <= 1.0


class LooksRight(torch.nn.Module):
    """A fake teacher whose logits at column x are a function of the image at column x + K only."""

    K = 3

    def __init__(self, n_planes: int) -> None:
        super().__init__()
        self.scale = torch.nn.Parameter(torch.linspace(-2.0, 2.0, n_planes).view(1, -1, 1, 1))

    def forward(self, img: torch.Tensor, grid: torch.Tensor):
        v = img.mean(dim=1, keepdim=True)
        shifted = torch.nn.functional.pad(v[..., self.K :], (0, self.K))  # out(x) = v(x + K)
        logits = self.scale * shifted
        return logits, torch.full_like(logits, 0.5), torch.zeros(img.shape[0], logits.shape[1])


def test_look_offset_of_a_network_that_looks_right() -> None:
    """d at x depends on column x + 3 only: offset +3 exactly; the mirror branch, flipped back,
    depends on x - 3: offset -3."""
    cfg = Config.preset("tiny")
    for k, v in {"width": 96, "height": 64, "n_vertical": 5, "n_ground": 0, "planes": "vertical-only"}.items():
        setattr(cfg, k, v)
    torch.manual_seed(0)
    img = torch.rand(1, 3, cfg.height, cfg.width)
    d, d_ff = look_offset(LooksRight(cfg.n_planes), cfg, img)
    assert d == pytest.approx(3.0, abs=1e-4) and d_ff == pytest.approx(-3.0, abs=1e-4)


def test_picture_panel_layout_and_band_tints() -> None:
    h, w = 6, 10
    hid_r, hid_m = np.zeros((h, w), bool), np.zeros((h, w), bool)
    hid_r[:, 2], hid_m[:, 7] = True, True
    ones, zeros = np.ones((h, w)), np.zeros((h, w))
    img = np.full((h, w, 3), 9, np.uint8)
    arr = panel(img, ones, zeros, zeros, ones, ones, hid_r, hid_m)
    assert arr.shape == (3 * h + 8, 2 * w + 4, 3) and arr.dtype == np.uint8
    assert (arr[:h, :w] == 9).all()  # the image tile is untouched
    m_rl = arr[2 * h + 8 :, :w]  # bottom-left tile: M_RL = 1 (white), bands tinted
    assert m_rl[0, 2].tolist() == [243, 158, 158]  # 0.55 * 255 + 0.45 * (230, 40, 40)
    assert m_rl[0, 7].tolist() == [158, 189, 248]  # 0.55 * 255 + 0.45 * (40, 110, 240)
    assert m_rl[0, 0].tolist() == [255, 255, 255]
