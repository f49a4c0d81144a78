"""Sequence loader on a tiny synthetic world (known poses), and short mono / ms runs end to end."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from planedepth_train.checkpoint import load_checkpoint
from planedepth_train.config import Config, ConfigError
from planedepth_train.data import DataError, StereoDataset, image_path, load_image, read_split, resize_image
from planedepth_train.sequence_data import SequenceDataset, append_mirrored_sequence, read_poses, relative_pose
from planedepth_train.synth.__main__ import main as synth_main
from planedepth_train.train import main as train_main

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def world(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("seq")
    assert (
        synth_main(
            [
                "--out",
                str(root),
                "--drives",
                "2",
                "--frames",
                "6",
                "--seed",
                "5",
                "--width",
                "207",
                "--height",
                "63",
                "--lidar",
                "none",
                "--workers",
                "1",
                "--val-fraction",
                "0",
            ]
        )
        == 0
    )
    return root


def cfg(*extra: str) -> Config:
    return Config.preset("tiny").override(["width=128", "height=64", "n_vertical=9", "n_ground=4", *extra])


def test_items_hold_the_neighbours_with_the_stereo_crop(world: Path) -> None:
    split = world / "splits" / "train_files.txt"
    c = cfg()
    seq, st = SequenceDataset(world, split, c), StereoDataset(world, split, c)
    for key in [(0, 11), (1, 12), (2, 13)]:
        a, b = seq[key], st[key]
        for k in ("color_l", "color_r", "aug_l", "aug_r", "grid"):  # same draws, same resize-crop
            assert torch.equal(a[k], b[k]), k
        assert a["seq_l"].shape == (2, 3, 64, 128) and a["seq_aug_r"].shape == (2, 3, 64, 128)
    # without augmentation the neighbours are the resized frames t-1, t+1 of the line's camera
    plain = SequenceDataset(world, split, c, augment=False)
    line = read_split(split)[0]
    item = plain[0]
    for j, f in enumerate((-1, 1)):
        p = image_path(world, type(line)(line.folder, line.frame + f, line.side), line.side)
        want = resize_image(load_image(p)[None], 64, 128)[0]
        want = want.flip(-1) if line.side == "r" else want
        assert torch.equal(item["seq_l"][j], want)


def test_pose_prior_is_the_true_motion(world: Path) -> None:
    split = world / "splits" / "train_files.txt"
    line = read_split(split)[0]
    poses = read_poses(world / line.folder / "poses.txt")
    item = SequenceDataset(world, split, cfg(), augment=False)[0]
    for j, f in enumerate((-1, 1)):
        t = relative_pose(poses, line.frame, line.frame + f)[:3, 3]
        assert np.isclose(float(item["t_norm"][j]), np.linalg.norm(t), rtol=1e-6)
    # 6-11 m/s at 10 frames/s (docs/synth.md), mostly along the optical axis
    assert 0.5 < float(item["t_norm"].min()) and float(item["t_norm"].max()) < 1.3
    fwd = relative_pose(poses, line.frame, line.frame + 1)[:3, 3]
    assert fwd[2] < -0.5  # the camera moves forward: points come closer (X_s = R X_t + t)


def test_mirrored_batch_swaps_cameras_with_their_neighbours(world: Path) -> None:
    ds = SequenceDataset(world, world / "splits" / "train_files.txt", cfg())
    batch = {k: torch.stack([ds[(0, 3)][k]]) for k in ds[(0, 3)]}
    m = append_mirrored_sequence(batch)
    assert m["seq_l"].shape[0] == 2 and torch.equal(m["seq_l"][1], batch["seq_r"][0].flip(-1))
    assert torch.equal(m["color_l"][1], batch["color_r"][0].flip(-1))


def test_bad_input_is_a_clear_error(world: Path, tmp_path: Path) -> None:
    folder = read_split(world / "splits" / "train_files.txt")[0].folder
    first = tmp_path / "first.txt"
    first.write_text(f"{folder} 0 l\n")  # frame 0 has no t-1
    with pytest.raises(DataError, match="0000000000|not found"):
        SequenceDataset(world, first, cfg())
    bad = tmp_path / "poses.txt"
    bad.write_text("1 0 0\n")
    with pytest.raises(DataError, match="poses.txt:1"):
        read_poses(bad)


@pytest.mark.parametrize("mode", ["mono", "ms"])
def test_short_run_end_to_end(world: Path, tmp_path: Path, mode: str) -> None:
    out = tmp_path / "run"
    rc = train_main(
        [
            "--config",
            "tiny",
            "--data-root",
            str(world),
            "--train-split",
            str(world / "splits" / "train_files.txt"),
            "--out",
            str(out),
            "--mode",
            mode,
            "--steps",
            "2",
            "width=128",
            "height=64",
            "n_vertical=9",
            "n_ground=4",
            "batch_size=2",
            "log_every=1",
        ]
    )
    assert rc == 0
    state = load_checkpoint(out / "last.ckpt")  # weights_only=True, as every load
    assert state["config"]["mode"] == mode and "pose_net" in state and state["step"] == 2
    rows = (out / "log.csv").read_text().splitlines()
    assert len(rows) == 3 and all(np.isfinite(float(r.split(",")[3])) for r in rows[1:])


def test_ms_warmup_trains_stereo_alone_first(world: Path, tmp_path: Path) -> None:
    out = tmp_path / "run"
    rc = train_main(
        [
            "--config",
            "tiny",
            "--data-root",
            str(world),
            "--train-split",
            str(world / "splits" / "train_files.txt"),
            "--out",
            str(out),
            "--mode",
            "ms",
            "--steps",
            "3",
            "width=128",
            "height=64",
            "n_vertical=9",
            "n_ground=4",
            "batch_size=2",
            "log_every=1",
            "mono_warmup=2",
        ]
    )
    assert rc == 0
    rows = [r.split(",") for r in (out / "log.csv").read_text().splitlines()]
    col = rows[0].index("mono_mll")
    assert [r[col] for r in rows[1:3]] == ["", ""]  # steps 1-2: the stereo objective only
    assert np.isfinite(float(rows[3][col]))  # step 3: the temporal term has joined
    with pytest.raises(ConfigError, match="mono_warmup"):
        cfg("mono_warmup=-1").validate()


def test_eigen_zhou_split_parses_with_both_neighbours(splits_dir: Path) -> None:
    """The monocular split (Zhou et al.) that KITTI MS/mono training reads: every line has a
    previous frame (frame >= 1; the list holds no first frames), both cameras appear."""
    train = read_split(splits_dir / "eigen_zhou" / "train_files.txt")
    val = read_split(splits_dir / "eigen_zhou" / "val_files.txt")
    assert (len(train), len(val)) == (39810, 4424)
    assert min(x.frame for x in train + val) >= 1
    assert {x.side for x in train} == {"l", "r"}
