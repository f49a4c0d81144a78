"""KITTI-layout stereo loading, resize, resize-crop grid, flips and the step sampler."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from PIL import Image

from planedepth_train.config import Config
from planedepth_train.data import (
    DataError,
    StepBatchSampler,
    StereoDataset,
    append_mirrored,
    image_path,
    load_image,
    read_split,
    resize_image,
)
from planedepth_train.rectify import crop_centre, crop_scale, flip_grid
from tests.reference.toy_stereo import write_toy_stereo

torch.set_num_threads(1)


@pytest.fixture()
def toy(tmp_path: Path) -> tuple[Path, Path]:
    return tmp_path, write_toy_stereo(tmp_path, n_frames=3, height=48, width=120, disparity=4)


def test_read_split_errors_name_file_and_line(tmp_path: Path) -> None:
    p = tmp_path / "s.txt"
    p.write_text("2011_09_26/2011_09_26_drive_0001_sync 5 l\n\nbad line here x\n")
    with pytest.raises(DataError, match=r"s.txt:3"):
        read_split(p)
    p.write_text("a/b 5 l\na/b 6 r\n")
    assert [(x.folder, x.frame, x.side) for x in read_split(p)] == [("a/b", 5, "l"), ("a/b", 6, "r")]
    with pytest.raises(DataError, match="not found"):
        read_split(tmp_path / "none.txt")


def test_png_then_jpeg_and_missing_image(toy: tuple[Path, Path]) -> None:
    root, split = toy
    line = read_split(split)[0]
    png = image_path(root, line, "r")
    assert png.suffix == ".png" and png.parent.parent.name == "image_03"
    Image.open(png).convert("RGB").save(png.with_suffix(".jpg"), quality=95)
    png.unlink()
    assert image_path(root, line, "r").suffix == ".jpg"
    assert load_image(image_path(root, line, "r")).shape == (3, 48, 120)
    png.with_suffix(".jpg").unlink()
    with pytest.raises(DataError, match="image_03/data/0000000000.png"):
        image_path(root, line, "r")


def test_resize_image_is_bicubic_align_corners_clamped() -> None:
    img = torch.zeros(1, 3, 6, 10)
    img[..., 5:] = 1.0  # a step edge: bicubic overshoots, the loader clamps
    out = resize_image(img, 12, 20)
    raw = F.interpolate(img, size=(12, 20), mode="bicubic", align_corners=True)
    assert float(raw.max()) > 1.0 and float(raw.min()) < 0.0
    assert torch.equal(out, raw.clamp(0, 1))
    # align_corners=True keeps the corner pixels exactly
    assert out[..., 0, 0].eq(0).all() and out[..., -1, -1].eq(1).all()
    assert resize_image(img, 6, 10) is img


def test_resize_crop_item_and_its_grid(toy: tuple[Path, Path]) -> None:
    root, split = toy
    cfg = Config.preset("tiny").override(["width=64", "height=32", "lr_flip=false", "color_aug=false"])
    ds = StereoDataset(root, split, cfg)
    item = ds[(0, 123)]
    assert item["color_l"].shape == (3, 32, 64) and item["grid"].shape == (2, 32, 64)
    grid = item["grid"][None]
    fs = crop_scale(grid).item()
    # the factor is at least max(0.75, 33/48, 65/120) and at most 1.5 of the 48x120 original
    wr = round((64 - 1) / fs) + 1
    assert 0.75 * 120 - 1 <= wr <= 1.5 * 120 + 1
    # the crop content is exactly the resized full frame cropped at the grid's window
    hr = int(round((32 - 1) / ((grid[0, 1, -1, 0] - grid[0, 1, 0, 0]).item() / 2))) + 1
    x0 = int(round((grid[0, 0, 0, 0].item() + 1) / 2 * (wr - 1)))
    y0 = int(round((grid[0, 1, 0, 0].item() + 1) / 2 * (hr - 1)))
    full = load_image(image_path(root, read_split(split)[0], "l"))[None]
    ref = resize_image(full, hr, wr)[0, :, y0 : y0 + 32, x0 : x0 + 64]
    assert torch.allclose(item["color_l"], ref, atol=1e-6)
    gx0, gy0 = crop_centre(grid)
    assert abs(gx0.item()) <= 1 - fs + 1e-6
    assert torch.equal(ds[(0, 123)]["grid"], item["grid"])  # same seed, same draw


def test_colour_aug_touches_the_network_input_only(toy: tuple[Path, Path]) -> None:
    root, split = toy
    base = Config.preset("tiny").override(["width=64", "height=32", "do_crop=false", "lr_flip=false"])
    plain = StereoDataset(root, split, base.override(["color_aug=false"]))
    aug = StereoDataset(root, split, base)
    changed = 0
    for seed in range(6):
        a, p = aug[(1, seed)], plain[(1, seed)]
        assert torch.equal(a["color_l"], p["color_l"]) and torch.equal(a["color_r"], p["color_r"])
        changed += int(not torch.equal(a["aug_l"], p["aug_l"]))
        assert float(a["aug_l"].min()) >= 0 and float(a["aug_l"].max()) <= 1
    assert changed >= 3


def test_lr_swap_and_mirror(toy: tuple[Path, Path]) -> None:
    root, split = toy
    cfg = Config.preset("tiny").override(["width=128", "height=32", "do_crop=false", "color_aug=false"])
    ds = StereoDataset(root, split, cfg)
    line = read_split(split)[0]
    left = resize_image(load_image(image_path(root, line, "l"))[None], 32, 128)[0]
    right = resize_image(load_image(image_path(root, line, "r"))[None], 32, 128)[0]
    flips = 0
    for seed in range(8):
        it = ds[(0, seed)]
        if torch.equal(it["color_l"], left):
            assert torch.equal(it["color_r"], right)
        else:
            assert torch.allclose(it["color_l"], right.flip(-1), atol=1e-5)
            assert torch.allclose(it["color_r"], left.flip(-1), atol=1e-5)
            flips += 1
    assert 0 < flips < 8


def test_append_mirrored_pairs() -> None:
    b = {k: torch.rand(2, 3, 4, 6) for k in ("color_l", "color_r", "aug_l", "aug_r")}
    b["grid"] = torch.rand(2, 2, 4, 6)
    m = append_mirrored(b)
    assert m["color_l"].shape[0] == 4
    assert torch.equal(m["color_l"][2:], b["color_r"].flip(-1))
    assert torch.equal(m["color_r"][2:], b["color_l"].flip(-1))
    assert torch.equal(m["aug_l"][2:], b["aug_r"].flip(-1))
    assert torch.equal(m["grid"][2:], flip_grid(b["grid"]))


def test_step_sampler_ranks_and_resume() -> None:
    one = list(StepBatchSampler(10, 4, 0, 7, seed=3))
    two = [list(StepBatchSampler(10, 4, 0, 7, seed=3, rank=r, world=2)) for r in range(2)]
    for s in range(7):
        assert one[s] == two[0][s] + two[1][s]
    assert list(StepBatchSampler(10, 4, 4, 7, seed=3)) == one[4:]
    assert len({i for b in one[:2] for i, _ in b}) == 8  # one epoch (2 steps) has no repeats
    assert one[:2] != one[2:4]  # a new permutation each epoch
    with pytest.raises(ValueError):
        StepBatchSampler(10, 3, 0, 1, seed=0, world=2)


def test_toy_gt_matches_its_disparity(toy: tuple[Path, Path]) -> None:
    root, _ = toy
    gt = np.asarray(
        Image.open(root / "2011_01_01/2011_01_01_drive_0001_sync/proj_depth/groundtruth/image_02/0000000000.png")
    )
    assert gt.dtype == np.uint16 and abs(gt[0, 0] / 256 - 0.54 * 0.58 * 120 / 4) < 1 / 256


@pytest.mark.parametrize("side", ["l", "r"])
def test_every_line_has_positive_disparity(toy: tuple[Path, Path], side: str) -> None:
    """The right view x samples the left view at x + d (d = 4 > 0) for l AND r lines: an r line
    (image_03, a right camera) is mirrored without a swap, so its pair keeps the geometry the
    planes model (a swap as well reversed it: half of every training split was unlearnable)."""
    root, split = toy
    lines = [ln.replace(" l", f" {side}") for ln in split.read_text().splitlines()]
    split.write_text("\n".join(lines) + "\n")
    cfg = Config.preset("tiny").override(["width=120", "height=48", "do_crop=false", "color_aug=false"])
    for augment in (False, True):  # and with the l/r swap-and-mirror of lr_flip
        ds = StereoDataset(root, split, cfg, augment=augment)
        for seed in range(4):
            it = ds[(0, seed)]
            assert torch.equal(it["color_r"][..., :-4], it["color_l"][..., 4:])
            assert not torch.equal(it["color_r"][..., 4:], it["color_l"][..., :-4])
