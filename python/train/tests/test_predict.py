"""planedepth_train.predict: the one predict-and-score path. Scores of analytic predictions; the
behaviours the old copies disagreed on (depth from the config's baseline, no disparity floor, a
frame without an evaluated pixel left out of the mean); `predict` against the numpy reference of
the `planedepth eval` protocol and against `planedepth infer` on the same synthetic frames."""

from __future__ import annotations

import dataclasses
import subprocess
from pathlib import Path

import numpy as np
import pytest
import torch
from PIL import Image

from planedepth_train import export
from planedepth_train.checkpoint import save_checkpoint
from planedepth_train.config import KITTI_FX_NORM, Config
from planedepth_train.data import gt_path, image_path, load_depth_png, load_image, read_split
from planedepth_train.metrics import EIGEN_CROP, abs_rel, depth_errors, ground_counts, mean_score, valid_mask
from planedepth_train.models import build_model
from planedepth_train.predict import predict, predict_batch, session_config
from planedepth_train.synth import SynthConfig, generate
from tests.reference import protocol

W, H = 128, 64


def test_scores_of_exact_and_halved_depth() -> None:
    gt = np.full((48, 96), 10.0, np.float32)
    assert abs_rel(gt, gt.copy()) == pytest.approx(0.0, abs=1e-12)
    assert abs_rel(gt, gt / 2) == pytest.approx(0.5, abs=1e-12)
    assert abs_rel(gt, gt * 1e3) == pytest.approx(7.0, abs=1e-12)  # clipped to 80 m
    assert abs_rel(gt, gt / 2, median_scaling=True) == pytest.approx(0.0, abs=1e-12)
    e = depth_errors(gt, gt * 1.2)
    assert e is not None and e["a1"] == 1.0 and e["rmse"] == pytest.approx(2.0, rel=1e-6)
    ground = np.where(np.arange(48)[:, None] >= 24, 0.9, 0.1).repeat(96, 1)
    truth = ground > 0.5
    assert ground_counts(ground, truth) == (48 * 96 // 2, 48 * 96 // 2)
    assert ground_counts(1 - ground, truth) == (0, 48 * 96)


def test_eigen_crop_is_the_protocols() -> None:
    for h, w in [(375, 1242), (64, 128), (370, 1226)]:
        r0, r1, c0, c1 = protocol.eigen_crop(h, w)
        mask = valid_mask(np.full((h, w), 5.0, np.float32))
        rows, cols = np.nonzero(mask)
        assert (rows.min(), rows.max() + 1, cols.min(), cols.max() + 1) == (r0, r1, c0, c1)
    assert EIGEN_CROP == (0.40810811, 0.99189189, 0.03594771, 0.96405229)


def test_frame_without_evaluated_pixel_is_left_out() -> None:
    """As `planedepth eval --keep-going`: no score (not 0.0), and the mean is over the others."""
    empty = np.zeros((48, 96), np.float32)  # no GT pixel
    assert abs_rel(empty, np.full_like(empty, 5.0)) is None
    gt = np.full((48, 96), 10.0, np.float32)
    assert mean_score([abs_rel(gt, gt / 2), abs_rel(empty, gt)]) == pytest.approx(0.5)
    assert mean_score([None, None]) is None


def test_non_positive_depth_is_an_error_not_floored() -> None:
    """As `planedepth eval`: a non-finite or non-positive depth in the mask is an error."""
    gt = np.full((48, 96), 10.0, np.float32)
    bad = gt.copy()
    bad[40, 50] = np.inf
    with pytest.raises(ValueError, match="non-positive"):
        abs_rel(gt, bad)
    bad[40, 50] = 0.0
    with pytest.raises(ValueError, match="non-positive"):
        abs_rel(gt, bad)


@pytest.fixture(scope="module")
def world(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("world") / "w"
    generate(
        SynthConfig(out=root, drives=2, frames=4, seed=4, width=300, height=90, lidar="none", test_drives=1, workers=1),
        progress=False,
    )
    return root


@pytest.fixture(scope="module")
def model(tmp_path_factory: pytest.TempPathFactory) -> tuple[torch.nn.Module, Config, Path]:
    """A tiny random network (ground logits pushed up, so some pixels are ground) and its export."""
    torch.set_num_threads(1)
    torch.manual_seed(3)
    cfg = dataclasses.replace(Config.preset("tiny"), width=W, height=H)
    net = build_model(cfg).eval()
    with torch.no_grad():
        net.heads.dispconv.conv.bias[cfg.n_vertical :] += 1.5
    d = tmp_path_factory.mktemp("model")
    ckpt = save_checkpoint(d / "m.ckpt", net, cfg, step=1)
    onnx_path = d / "tiny.onnx"
    assert export.main(["--checkpoint", str(ckpt), "--out", str(onnx_path), "--width", str(W), "--height", str(H)]) == 0
    return net, cfg, onnx_path


def test_depth_comes_from_the_configs_baseline(model, world: Path) -> None:
    net, cfg, _ = model
    line = read_split(world / "splits" / "test_files.txt")[0]
    img = load_image(image_path(world, line, "l"))
    for baseline in (0.54, 0.3):
        pred = predict(net, dataclasses.replace(cfg, baseline=baseline), img)
        # disparity in pixels of the map's own width: depth = B fx w / disp, with the config's B
        np.testing.assert_allclose(pred.depth, baseline * KITTI_FX_NORM * img.shape[-1] / pred.disp, rtol=1e-5)


def test_predict_matches_the_numpy_protocol(model, world: Path) -> None:
    """Abs Rel of predict's depth = the numpy reference scoring the network-size disparity."""
    net, cfg, _ = model
    for line in read_split(world / "splits" / "test_files.txt"):
        gt = load_depth_png(gt_path(world, line))
        img = load_image(image_path(world, line, line.side))
        ours = depth_errors(gt, predict(net, cfg, img, gt.shape).depth)
        disp = predict(net, cfg, img, (H, W)).disp  # pixels at the network width
        ref = protocol.evaluate_image(gt, disp, protocol.Options(pred_kind="disparity"))
        assert ours is not None
        for k in protocol.METRICS:
            assert ours[k] == pytest.approx(ref[k], rel=1e-5, abs=1e-7), k


def test_predict_matches_planedepth_infer(model, world: Path, planedepth_bin: Path, tmp_path: Path) -> None:
    """The torch module and the ONNX Runtime session through predict equal `planedepth infer`."""
    import onnxruntime as ort

    net, cfg, onnx_path = model
    lines = read_split(world / "splits" / "test_files.txt")
    paths = [image_path(world, line, "l") for line in lines]
    out = tmp_path / "out"
    r = subprocess.run(
        [
            str(planedepth_bin),
            "infer",
            *map(str, paths),
            "--out",
            str(out),
            "--model",
            str(onnx_path),
            "--outputs",
            "depth-npy,disp-npy,ground,confidence",
            "--no-legend",
            "--threads",
            "1",
        ],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr
    sess = ort.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
    scfg = session_config(sess)
    assert (scfg.width, scfg.height, scfg.baseline) == (W, H, cfg.baseline)
    imgs = torch.stack([load_image(p) for p in paths])
    for p, a, b in zip(paths, predict_batch(net, cfg, imgs), predict_batch(sess, scfg, imgs)):
        depth, disp = np.load(out / f"{p.stem}_depth.npy"), np.load(out / f"{p.stem}_disp.npy")
        for pred in (a, b):
            assert pred.depth.shape == depth.shape == (90, 300)
            assert np.abs(pred.depth - depth).max() / depth.max() < 1e-4
            assert np.abs(pred.disp / disp - 1).max() < 1e-4
            ground = np.asarray(Image.open(out / f"{p.stem}_ground.png"))
            assert (np.where(pred.ground > 0.5, 255, 0) == ground).mean() > 0.999
            conf = np.asarray(Image.open(out / f"{p.stem}_confidence.png")).astype(np.float64) / 255
            assert np.abs(pred.confidence - conf).max() < 1.5 / 255
        assert 0 < (a.ground > 0.5).mean() < 1
