"""Control 2 of bench/learn (`bench.learn.objective`): the stage-1 loss at a hand-made perfect
prediction is lower than at a shifted one; occlusion and regions; the command end to end."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch

from bench.learn.objective import loss_maps, main, occluded, region_map
from bench.learn.truth import truth_heads
from planedepth_train.config import Config
from planedepth_train.data import StereoDataset
from planedepth_train.rectify import full_grid
from planedepth_train.synth import SynthConfig, generate
from planedepth_train.train import main as train_main
from tests.reference.toy_stereo import write_toy_stereo

torch.set_num_threads(1)
SMALL = ["width=128", "height=64", "n_vertical=9", "n_ground=4"]


def test_the_truth_has_a_lower_loss_than_a_shifted_truth(tmp_path: Path) -> None:
    split = write_toy_stereo(tmp_path, n_frames=1, height=64, width=128, disparity=4)
    cfg = Config.preset("tiny").override(SMALL)
    item = StereoDataset(tmp_path, split, cfg, augment=False)[0]
    left, right, grid = item["color_l"][None], item["color_r"][None], full_grid(1, 64, 128)
    depth = torch.full((64, 128), cfg.baseline * 0.58 * 128 / 4.0)  # disparity 4 px
    no_ground = torch.zeros(64, 128, dtype=torch.bool)
    mll = {}
    for name, scale in (("truth", 1.0), ("near", 1 / 1.5), ("far", 1.5)):
        heads = truth_heads(cfg, depth * scale, no_ground, grid)
        m, _, disp = loss_maps(cfg, left, right, grid, heads)
        mll[name] = float(m[:, 8:-8].mean())  # away from the out-of-view border
        if name == "truth":  # the residual puts a plane exactly on the true disparity
            assert abs(float(disp[:, 8:-8].mean()) - 4.0) < 1e-3
    assert mll["truth"] < mll["near"] - 1.0 and mll["truth"] < mll["far"] - 1.0, mll


def test_occlusion_and_regions() -> None:
    cfg = Config.preset("tiny").override(SMALL)
    depth = torch.full((4, 128), cfg.baseline * 0.58 * 128 / 4.0)
    occ = occluded(depth, depth, cfg)
    assert occ[:, -4:].all() and not occ[:, :-4].any()  # right pixel x sees the left at x + 4
    near = depth.clone()
    near[:, 60:70] = depth[0, 0] / 4  # left pixels 60-69 at another depth: right 56-65 do not see theirs
    occ = occluded(near, depth, cfg)
    assert occ[:, 56:66].all() and not occ[:, :56].any() and not occ[:, 66:-4].any()
    assert region_map(np.array([[0, 1, 2, 3, 4, 5, 6, 12]])).tolist() == [[3, 0, 0, 1, 2, 1, 2, 2]]


def test_objective_command_end_to_end(tmp_path: Path) -> None:
    world = tmp_path / "world"
    generate(
        SynthConfig(
            out=world, drives=2, frames=4, seed=5, width=192, height=64, lidar="none", test_drives=1, workers=1
        ),
        progress=False,
    )
    run = tmp_path / "run"
    args = ["--config", "tiny", "--data-root", str(world), "--train-split", str(world / "splits" / "train_files.txt")]
    args += [
        "--out",
        str(run),
        "--steps",
        "1",
        "width=192",
        "height=64",
        "d_min=0.6",
        "d_max=90",
        "batch_size=2",
        "threads=1",
    ]
    assert train_main(args) == 0
    js, png = tmp_path / "o.json", tmp_path / "o.png"
    assert (
        main(["--world", str(world), "--ckpt", str(run / "last.ckpt"), "--json", str(js), "--picture", str(png)]) == 0
    )
    res = json.loads(js.read_text())
    assert res["truth_abs_rel"] < 0.05  # the truth encodes the true depth (49 + 14 planes)
    assert set(res["table"]) == {"model", "truth", "truth_best_sigma", "truth_model_sigma", "truth_side_vertical"}
    assert abs(sum(res["right_pixel_share"].values()) - 1.0) < 1e-9 and png.stat().st_size > 1000
    assert main(["--world", str(world), "--ckpt", str(tmp_path / "nope.ckpt")]) == 2
