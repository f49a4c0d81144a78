"""`planedepth eval --pred-ground --gt-ground` against the numpy reference
(tests/reference/ground.py) on a small fake set with every mask format."""

from __future__ import annotations

import csv
import json
import math
import subprocess
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from tests.reference import fake_kitti, ground, protocol

GT_H, GT_W = 48, 160
PRED_H, PRED_W = 52, 176


def _ground_mask(rng: np.random.Generator, h: int, w: int, horizon: float) -> np.ndarray:
    """uint8 like the synth world's ground_mask: 255 road, 128 sidewalk, 64 terrain, 0 other."""
    r = np.arange(h)[:, None] / h
    c = np.arange(w)[None, :] / w
    m = np.zeros((h, w), np.uint8)
    m[(r > horizon) & (np.abs(c - 0.5) < 0.3)] = 255
    m[(r > horizon) & (np.abs(c - 0.5) >= 0.3)] = 128
    m[(r > horizon + 0.3) & (c < 0.1)] = 64
    m[rng.random((h, w)) < 0.02] = 0
    return m


def _write_set(root: Path, kind: str) -> tuple[dict, dict, dict, dict]:
    rng = np.random.default_rng(7)
    dirs = {k: root / k for k in ("gt", "pred", "gt_ground", "pred_ground")}
    for d in dirs.values():
        d.mkdir(parents=True)
    gts, preds, gmasks, pmasks = {}, {}, {}, {}
    writers = ["png_small", "npy_bool", "npy_u8", "npy_f32", "ground_png"]
    for i, how in enumerate(writers):
        name = f"{i:06d}"
        g = rng.uniform(2, 70, (GT_H, GT_W)).astype(np.float32)
        g[rng.random((GT_H, GT_W)) < 0.7] = 0
        gts[name] = g
        np.save(dirs["gt"] / f"{name}.npy", g)
        p = fake_kitti.synthetic_prediction(g, PRED_W, PRED_H, kind, seed=i)
        preds[name] = p
        np.save(dirs["pred"] / f"{name}.npy", p)
        gm = _ground_mask(rng, GT_H, GT_W, 0.45 + 0.02 * i)
        Image.fromarray(gm).save(dirs["gt_ground"] / f"{name}.png")
        gmasks[name] = gm != 0
        pd = dirs["pred_ground"]
        if how == "png_small":  # another size: resized by nearest neighbour
            pm = np.where(_ground_mask(rng, 30, 100, 0.5) != 0, 255, 0).astype(np.uint8)
            Image.fromarray(pm).save(pd / f"{name}.png")
            pmasks[name] = pm != 0
        elif how == "npy_bool":
            pm = _ground_mask(rng, GT_H, GT_W, 0.4) != 0
            np.save(pd / f"{name}.npy", pm)
            pmasks[name] = pm
        elif how == "npy_u8":
            pm = (_ground_mask(rng, 64, 200, 0.5) != 0).astype(np.uint8)
            np.save(pd / f"{name}.npy", pm)
            pmasks[name] = pm != 0
        elif how == "npy_f32":
            pm = rng.random((GT_H, GT_W)).astype(np.float32)
            np.save(pd / f"{name}.npy", pm)
            pmasks[name] = pm > 0.5
        else:  # infer's naming, all ground
            Image.fromarray(np.full((GT_H, GT_W), 255, np.uint8)).save(pd / f"{name}_ground.png")
            pmasks[name] = np.ones((GT_H, GT_W), bool)
    return dirs, gts, preds, {"gt": gmasks, "pred": pmasks}


@pytest.mark.parametrize("kind", ["disparity", "depth"])
def test_ground_metrics_match_reference(planedepth_bin: Path, tmp_path: Path, kind: str) -> None:
    dirs, gts, preds, masks = _write_set(tmp_path, kind)
    js, per = tmp_path / "m.json", tmp_path / "per.csv"
    r = subprocess.run(
        [
            str(planedepth_bin),
            "eval",
            "--gt",
            dirs["gt"],
            "--pred",
            dirs["pred"],
            "--pred-kind",
            kind,
            "--crop",
            "none",
            "--gt-ground",
            dirs["gt_ground"],
            "--pred-ground",
            dirs["pred_ground"],
            "--json",
            js,
            "--per-image",
            per,
        ],
        capture_output=True,
        text=True,
        check=False,
    )
    assert r.returncode == 0, r.stderr
    o = protocol.Options(pred_kind=kind, crop="none")
    ref_per = {}
    for name in sorted(gts):
        ref_per[name] = ground.evaluate_image(preds[name], masks["pred"][name], masks["gt"][name], o)
        # The reader sees the same masks the writer meant (formats and naming).
        assert ground.read_mask(ground.find_mask(dirs["pred_ground"], name)).shape[0] > 0
    want = ground.summarize(list(ref_per.values()))
    got = json.loads(js.read_text())
    assert set(ground.KEYS) <= set(got)
    for k in ground.KEYS:
        assert got[k] == pytest.approx(want[k], rel=1e-9, abs=1e-12), k
    # Not vacuous: partial overlaps and a real roughness.
    assert 0.2 < want["ground_iou"] < 0.95 and want["ground_roughness"] > 0.01
    assert want["ground_iou_pooled"] != pytest.approx(want["ground_iou"], rel=1e-6)
    # Depth metrics are still those of the depth protocol.
    depth_want = protocol.evaluate(gts, preds, o)
    assert got["abs_rel"] == pytest.approx(depth_want["abs_rel"], rel=1e-9)
    rows = list(csv.DictReader(per.open()))
    assert [x["name"] for x in rows] == sorted(gts)
    for x in rows:
        ref = ref_per[x["name"]]
        for k in ("ground_iou", "ground_precision", "ground_recall", "ground_roughness"):
            assert float(x[k]) == pytest.approx(ref[k], rel=1e-9, abs=1e-12), (x["name"], k)
        n_p, n_g, inter = ref["counts"]
        assert (int(x["ground_pred_pixels"]), int(x["ground_gt_pixels"]), int(x["ground_inter_pixels"])) == (
            n_p,
            n_g,
            inter,
        )
    assert "ground_iou_pooled" in r.stdout and not math.isnan(got["ground_roughness"])


def test_reference_roughness_of_a_ramp() -> None:
    """The reference itself: D = a*row gives roughness a on an all-ground mask (up to the
    f32 rounding of the depth round trip D -> depth -> D)."""
    o = protocol.Options(pred_kind="disparity", baseline=1.0, fx_norm=1.0)
    rows = np.arange(10, dtype=np.float32)[:, None]
    disp = np.broadcast_to(8.0 + 0.5 * rows, (10, 16)).astype(np.float32)  # pred width = GT width
    r = ground.evaluate_image(disp, np.ones((10, 16), bool), np.ones((10, 16), bool), o)
    assert r["ground_roughness"] == pytest.approx(0.5, rel=1e-6)
    assert (r["ground_iou"], r["ground_precision"], r["ground_recall"]) == (1.0, 1.0, 1.0)
