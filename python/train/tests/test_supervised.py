"""The supervised ceiling (`supervision=depth`): the GT follows the item's views and crop, the
loss is zero at the truth, and a few steps lower it."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np
import torch
from PIL import Image

from planedepth_train.config import Config, ConfigError
from planedepth_train.data import image_path, load_depth_png, load_image, read_split, resize_image
from planedepth_train.models import build_model
from planedepth_train.supervised import DepthDataset, composed_depth, depth_objective, log_depth_l1
from planedepth_train.train import main
from tests.reference.toy_stereo import write_toy_stereo

torch.set_num_threads(1)


def toy(tmp_path: Path, side: str = "l") -> Path:
    """Toy stereo at 128x64 with a left-right depth ramp as GT of both cameras (mirroring shows)."""
    split = write_toy_stereo(tmp_path, n_frames=2, height=64, width=128, disparity=4)
    drive = tmp_path / read_split(split)[0].folder / "proj_depth" / "groundtruth"
    ramp = np.tile(np.linspace(5.0, 40.0, 128, dtype=np.float32), (64, 1))
    for f in range(2):
        Image.fromarray((ramp * 256).astype(np.uint16)).save(drive / "image_02" / f"{f:010d}.png")
    shutil.copytree(drive / "image_02", drive / "image_03")
    split.write_text(split.read_text().replace(" l\n", f" {side}\n"))
    return split


def test_log_depth_l1_is_zero_at_the_truth_and_skips_pixels_without_gt() -> None:
    gt = torch.tensor([[[[10.0, 20.0, 0.0, 90.0]]]])
    assert float(log_depth_l1(gt.clone(), gt)) == 0.0
    pred = torch.tensor([[[[20.0, 40.0, 5.0, 1.0]]]])  # the last two have no valid GT
    assert math.isclose(float(log_depth_l1(pred, gt)), math.log(2.0), rel_tol=1e-6)


def test_the_gt_follows_the_views_and_the_crop(tmp_path: Path) -> None:
    for side in ("l", "r"):
        split = toy(tmp_path / side, side)
        root = tmp_path / side
        cfg = Config.preset("tiny").override(["width=128", "height=64", "color_aug=false", "do_crop=false"])
        ds = DepthDataset(root, split, cfg)
        line = ds.lines[0]
        mirrored_seen = set()
        for seed in range(8):
            item = ds[(0, seed)]
            cam, mirrored = ds.views(line, seed)
            img = load_image(image_path(root, line, cam))
            img = img.flip(-1) if mirrored else img
            assert torch.equal(item["color_l"], resize_image(img[None], 64, 128)[0])  # the same draw
            want = load_depth_png(root / line.folder / "proj_depth" / "groundtruth" / "image_02" / "0000000000.png")
            want = want[:, ::-1] if mirrored else want
            assert np.array_equal(item["depth_l"][0].numpy(), want)  # full grid at full size: identity
            mirrored_seen.add(mirrored)
        assert mirrored_seen == {False, True}
    # under a resize-crop the GT is sampled at the crop's grid: the ramp's columns move with it
    crop = Config.preset("tiny").override(["width=64", "height=32", "color_aug=false", "lr_flip=false"])
    item = DepthDataset(tmp_path / "l", tmp_path / "l" / "toy_files.txt", crop)[(0, 3)]
    gx = item["grid"][0, 0]  # original-frame x in [-1, 1] of each crop column
    ramp = 5.0 + 35.0 * (gx + 1.0) / 2.0
    assert torch.allclose(item["depth_l"][0, 0], ramp, atol=35.0 / 127 + 1e-3)


def test_the_loss_is_minimal_at_the_truth_and_a_few_steps_lower_it(tmp_path: Path) -> None:
    split = toy(tmp_path)
    cfg = Config.preset("tiny").override(["width=128", "height=64", "n_vertical=9", "n_ground=4", "supervision=depth"])
    torch.manual_seed(0)
    model = build_model(cfg)
    ds = DepthDataset(tmp_path, split, cfg, augment=False)
    batch = {k: v[None] for k, v in ds[0].items()}
    depth, _ = composed_depth(model(batch["aug_l"], batch["grid"]), batch["grid"], cfg)
    assert float(log_depth_l1(depth.detach(), depth.detach())) == 0.0
    opt = torch.optim.Adam(model.parameters(), lr=1e-3, betas=(0.5, 0.999))
    losses = []
    for _ in range(8):
        out = depth_objective(model, batch, cfg)
        opt.zero_grad()
        out.total.backward()
        opt.step()
        losses.append(float(out.total.detach()))
    assert losses[-1] < 0.7 * losses[0], losses
    # and through the training entry point (mirrored half, log.csv)
    out_dir = tmp_path / "run"
    args = ["--config", "tiny", "--data-root", str(tmp_path), "--train-split", str(split), "--out", str(out_dir)]
    args += ["--steps", "3", "width=128", "height=64", "batch_size=2", "n_vertical=9", "n_ground=4"]
    assert main([*args, "supervision=depth", "log_every=1", "threads=1"]) == 0
    head, *rows = (out_dir / "log.csv").read_text().splitlines()
    col = head.split(",").index("total")
    assert len(rows) == 3 and all(0.0 < float(r.split(",")[col]) < 10.0 for r in rows)


def test_supervision_depth_is_stage_one_stereo_only() -> None:
    for bad in (["mode=mono"], ["stage=3"]):
        try:
            Config.preset("tiny").override(["supervision=depth", *bad]).validate()
        except ConfigError as e:
            assert "supervision=depth" in str(e)
        else:
            raise AssertionError(bad)
