"""`planedepth export-gt` and `planedepth eval` against the independent numpy reference
(tests/reference) on a generated fake-KITTI tree."""

from __future__ import annotations

import csv
import json
import subprocess
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from tests.reference import fake_kitti, protocol
from tests.reference import gt as ref_gt

N_FRAMES = 4


@pytest.fixture(scope="module")
def kitti(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("kitti")
    split = fake_kitti.write_fake_kitti(root, N_FRAMES, 20000, seed=3)
    return root, split


def run(exe: Path, *args: object) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(exe), *map(str, args)], capture_output=True, text=True, check=False)


def split_lines(split: Path) -> list[tuple[str, int]]:
    return [(ln.split()[0], int(ln.split()[1])) for ln in split.read_text().splitlines()]


def test_export_gt_velodyne_equals_reference(planedepth_bin: Path, kitti, tmp_path: Path) -> None:
    root, split = kitti
    out = tmp_path / "gt"
    r = run(planedepth_bin, "export-gt", "--kitti-root", root, "--split", split, "--out", out)
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in out.iterdir()) == [f"{i:06d}.npy" for i in range(N_FRAMES)]
    for i, (folder, frame) in enumerate(split_lines(split)):
        date = folder.split("/")[0]
        velo = root / folder / "velodyne_points" / "data" / f"{frame:010d}.bin"
        want = ref_gt.generate_depth_map(root / date, velo)
        got = np.load(out / f"{i:06d}.npy")
        assert got.dtype == np.float32 and got.shape == (375, 1242)
        assert (want > 0).sum() > 1000
        np.testing.assert_array_equal(got, want)
    npz = tmp_path / "gt.npz"
    r = run(planedepth_bin, "export-gt", "--kitti-root", root, "--split", split, "--out", npz)
    assert r.returncode == 0, r.stderr
    with np.load(npz) as z:
        assert sorted(z.files) == [f"{i:06d}" for i in range(N_FRAMES)]
        for k in z.files:
            np.testing.assert_array_equal(z[k], np.load(out / f"{k}.npy"))


@pytest.mark.parametrize("scale", [256, 255])
def test_export_gt_improved(planedepth_bin: Path, kitti, tmp_path: Path, scale: int) -> None:
    root, split = kitti
    out = tmp_path / "imp"
    r = run(
        planedepth_bin,
        "export-gt",
        "--kitti-root",
        root,
        "--split",
        split,
        "--out",
        out,
        "--source",
        "improved",
        "--improved-root",
        root / "improved",
        "--png-scale",
        scale,
    )
    assert r.returncode == 0, r.stderr
    for i, (folder, frame) in enumerate(split_lines(split)):
        drive = folder.split("/")[1]
        png = root / "improved" / "train" / drive / "proj_depth" / "groundtruth" / "image_02" / f"{frame:010d}.png"
        raw = np.array(Image.open(png)).astype(np.float32)
        np.testing.assert_array_equal(np.load(out / f"{i:06d}.npy"), raw / np.float32(scale))


def _gt_arrays(planedepth_bin: Path, kitti, tmp_path: Path) -> dict[str, np.ndarray]:
    root, split = kitti
    out = tmp_path / "gt"
    assert run(planedepth_bin, "export-gt", "--kitti-root", root, "--split", split, "--out", out).returncode == 0
    return {p.stem: np.load(p) for p in sorted(out.iterdir())}


CASES = [
    ("depth", "eigen", False, np.float32),
    ("depth", "none", True, np.float64),
    ("disparity", "eigen", False, np.float32),
    ("disparity", "eigen", True, np.float64),
]


@pytest.mark.parametrize("kind,crop,median,dtype", CASES)
def test_eval_matches_reference(planedepth_bin: Path, kitti, tmp_path: Path, kind, crop, median, dtype) -> None:
    gts = _gt_arrays(planedepth_bin, kitti, tmp_path)
    preds = {
        k: fake_kitti.synthetic_prediction(g, 1280, 384, kind, seed=i).astype(dtype)
        for i, (k, g) in enumerate(gts.items())
    }
    pdir = tmp_path / "pred"
    pdir.mkdir()
    for k, v in preds.items():
        np.save(pdir / f"{k}.npy", v)
    npz = tmp_path / "pred.npz"
    (np.savez_compressed if dtype == np.float64 else np.savez)(npz, **preds)
    o = protocol.Options(pred_kind=kind, crop=crop, median_scaling=median)
    want = protocol.evaluate(gts, {k: v.astype(np.float32) for k, v in preds.items()}, o)
    flags = ["--pred-kind", kind, "--crop", crop] + (["--median-scaling"] if median else [])
    for pred in (pdir, npz):
        js, csv_path = tmp_path / f"{pred.name}.json", tmp_path / f"{pred.name}.csv"
        r = run(
            planedepth_bin,
            "eval",
            "--gt",
            tmp_path / "gt",
            "--pred",
            pred,
            *flags,
            "--json",
            js,
            "--per-image",
            csv_path,
        )
        assert r.returncode == 0, r.stderr
        got = json.loads(js.read_text())
        assert set(got) == set(protocol.METRICS) | {"n_images", "n_pixels"}
        assert got["n_images"] == N_FRAMES and got["n_pixels"] == want["n_pixels"]
        for m in protocol.METRICS:
            assert got[m] == pytest.approx(want[m], rel=1e-9, abs=1e-12), m
        row = "".join(f"&{want[m]: 8.3f}  " for m in protocol.METRICS) + "\\\\"
        assert row in r.stdout
        rows = list(csv.DictReader(csv_path.open()))
        assert [x["name"] for x in rows] == sorted(gts)
        for x in rows:
            ref = protocol.evaluate_image(gts[x["name"]], preds[x["name"]], o)
            assert int(x["n_pixels"]) == ref["n_pixels"]
            assert float(x["scale"]) == pytest.approx(ref["scale"], rel=1e-12)
            assert float(x["abs_rel"]) == pytest.approx(ref["abs_rel"], rel=1e-9)
    # The metrics are plausible for the synthetic scene, so the test is not vacuous.
    assert 0.05 < want["abs_rel"] < 5 and 0.0 <= want["a1"] < 1


def test_reference_resize_matches_cv2_when_available() -> None:
    cv2 = pytest.importorskip("cv2")
    a = np.random.default_rng(0).uniform(0.1, 100, (384, 1280)).astype(np.float32)
    np.testing.assert_allclose(protocol.resize_linear(a, 375, 1242), cv2.resize(a, (1242, 375)), rtol=1e-5)
