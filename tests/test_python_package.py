"""The Python package `planedepth` (crates/planedepth-py): equal to `planedepth infer` bit for
bit, its argument checks, batches, the metadata dict, points and the released GIL."""

from __future__ import annotations

import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

planedepth = pytest.importorskip("planedepth")

REPO = Path(__file__).resolve().parents[1]
MODEL = REPO / "models" / "planedepth-tiny-synth.onnx"
EXAMPLES = sorted((REPO / "examples").glob("synth_*.png"))


def rgb(path: Path) -> np.ndarray:
    return np.asarray(Image.open(path).convert("RGB"))


@pytest.fixture(scope="module")
def predictor():
    return planedepth.Predictor(MODEL, threads=1)


@pytest.mark.parametrize("post", ["none", "edge"])
def test_predict_equals_infer_bit_for_bit(planedepth_bin: Path, predictor, tmp_path: Path, post: str) -> None:
    out = tmp_path / "out"
    subprocess.run(
        [
            planedepth_bin,
            "infer",
            *map(str, EXAMPLES),
            "--out",
            out,
            "--model",
            MODEL,
            "--threads",
            "1",
            "--batch",
            "1",
            "--post-process",
            post,
            "--outputs",
            "depth-npy,disp-npy",
            "--quiet",
        ],
        check=True,
    )
    for path in EXAMPLES:
        pred = predictor.predict(rgb(path), post_process=post)
        depth = np.load(out / f"{path.stem}_depth.npy")
        disp = np.load(out / f"{path.stem}_disp.npy")
        assert pred.depth.dtype == np.float32 and pred.depth.shape == depth.shape
        assert np.array_equal(pred.depth.view(np.uint32), depth.view(np.uint32)), path.name
        assert np.array_equal(pred.disparity.view(np.uint32), disp.view(np.uint32)), path.name


def test_info_points_and_masks(predictor) -> None:
    info = predictor.info
    assert (info["width"], info["height"], info["n_planes"]) == (192, 64, 63)
    assert info["training_data"] == "synthetic" and info["config"] == "tiny"
    assert planedepth.__version__ == "0.1.0"
    pred = predictor.predict(rgb(EXAMPLES[0]))
    h, w = pred.depth.shape
    fx, fy, cx, cy = pred.intrinsics
    assert fx == pytest.approx(0.58 * w) and (cx, cy) == (w / 2, h / 2)
    valid = pred.depth > 0
    pts = pred.points()
    assert pts.shape == (int(valid.sum()), 3) and pts.dtype == np.float32
    np.testing.assert_array_equal(pts[:, 2], pred.depth[valid])
    # the first valid pixel in row-major order: x = (u - cx) z / fx
    v, u = np.argwhere(valid)[0]
    assert pts[0, 0] == pytest.approx((u - cx) * pred.depth[v, u] / fx, rel=1e-6)
    mask = pred.ground_mask()
    assert mask.dtype == np.bool_ and np.array_equal(mask, pred.ground > 0.5)
    assert 0.05 < mask.mean() < 0.6  # road scenes: the lower part is ground
    assert mask[-1].mean() > 0.5 and not mask[0].any()
    assert ((pred.confidence >= 0) & (pred.confidence <= 1)).all()


def test_batches_of_different_sizes_and_own_intrinsics(predictor) -> None:
    a = rgb(EXAMPLES[0])
    b = np.ascontiguousarray(rgb(EXAMPLES[1])[:100, :300])
    preds = predictor.predict([a, b], intrinsics=(700.0, 700.0, 150.0, 50.0))
    assert [p.depth.shape for p in preds] == [a.shape[:2], b.shape[:2]]
    assert preds[1].intrinsics == (700.0, 700.0, 150.0, 50.0)
    # depth = 0.54 fx / disparity with the given fx
    d, z = preds[1].disparity, preds[1].depth
    np.testing.assert_allclose(z[d > 0], 0.54 * 700.0 / d[d > 0], rtol=1e-6)


@pytest.mark.parametrize(
    "image,error,text",
    [
        (np.zeros((10, 10, 3), np.float32), TypeError, "dtype uint8"),
        (np.zeros((10, 10, 4), np.uint8), ValueError, "shape (H, W, 3)"),
        (np.zeros((10, 10), np.uint8), ValueError, "shape (H, W, 3)"),
        (np.zeros((0, 10, 3), np.uint8), ValueError, "empty"),
        (np.zeros((10, 20, 3), np.uint8)[:, ::2], ValueError, "not C-contiguous"),
        ("image.png", TypeError, "numpy.ndarray"),
        ([], ValueError, "empty"),
        ([np.zeros((4, 4, 3), np.uint8), np.zeros((4, 4), np.uint8)], ValueError, "image[1]"),
    ],
)
def test_bad_arrays_raise_clear_errors(predictor, image, error, text: str) -> None:
    with pytest.raises(error) as e:
        predictor.predict(image)
    assert text in str(e.value)


def test_bad_options_and_models(predictor, tmp_path: Path) -> None:
    img = np.zeros((8, 8, 3), np.uint8)
    with pytest.raises(ValueError, match="post_process"):
        predictor.predict(img, post_process="sharp")
    with pytest.raises(ValueError, match="fx"):
        predictor.predict(img, intrinsics=(0.0, 1.0, 0.0, 0.0))
    with pytest.raises(FileNotFoundError, match="absent.onnx"):
        planedepth.Predictor(tmp_path / "absent.onnx")
    junk = tmp_path / "junk.onnx"
    junk.write_bytes(b"not a model")
    with pytest.raises(planedepth.ModelError, match="junk.onnx"):
        planedepth.Predictor(junk)
    with pytest.raises(ValueError, match="device"):
        planedepth.Predictor(MODEL, device="tpu")


def test_the_gil_is_released_while_predicting(predictor) -> None:
    frames = [rgb(p) for p in EXAMPLES] * 4
    ticks = 0
    done = threading.Event()

    def count() -> None:
        nonlocal ticks
        while not done.is_set():
            ticks += 1
            time.sleep(0.001)

    t = threading.Thread(target=count)
    t.start()
    t0 = time.perf_counter()
    predictor.predict(frames)
    wall = time.perf_counter() - t0
    done.set()
    t.join()
    # with the GIL held the counter would not move at all during the call
    assert ticks > 0.2 * wall / 0.001 * 0.5, (ticks, wall)


def test_fit_crop_is_the_band_alone_with_nan_around(predictor) -> None:
    band = np.ascontiguousarray(rgb(EXAMPLES[0])[:, :564])  # 564x188: the model's 3:1
    tall = np.full((423, 564, 3), 90, np.uint8)  # 4:3; the band at rows 118..306 (crop_y 0.5)
    tall[118:306] = band
    alone = predictor.predict(band)
    crop = predictor.predict(tall, fit="crop")
    for name in ("depth", "disparity", "ground", "confidence"):
        got, want = getattr(crop, name), getattr(alone, name)
        assert got.shape == (423, 564)
        assert np.array_equal(got[118:306], want), name
        assert np.isnan(got[:118]).all() and np.isnan(got[306:]).all(), name
    assert len(crop.points()) == len(alone.points())
    assert np.array_equal(predictor.predict(band, fit="crop", crop_y=0.9).depth, alone.depth)
    # the KITTI default has square pixels: fy = fx
    fx, fy, _, cy = crop.intrinsics
    assert fy == fx and cy == 423 / 2
    with pytest.raises(ValueError, match="crop_y"):
        predictor.predict(tall, crop_y=0.2)
    with pytest.raises(ValueError, match="fit must be"):
        predictor.predict(tall, fit="stretch")
