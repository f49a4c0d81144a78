"""Plane maps, crop grid, f_s and R_C pinned to tests/golden/planes.json (independent numpy)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from planedepth_train import planes, rectify
from planedepth_train.config import Config

torch.set_num_threads(1)
GOLDEN = Path(__file__).resolve().parents[3] / "tests" / "golden" / "planes.json"


def arr(d: dict) -> np.ndarray:
    return np.asarray(d["data"], dtype=np.float64).reshape(d["shape"])


def cases() -> list[dict]:
    assert GOLDEN.is_file(), f"{GOLDEN} is missing: run tests/golden/reference.py"
    return json.loads(GOLDEN.read_text())["cases"]


def cfg_of(meta: dict | None = None) -> Config:
    cfg = Config.preset("paper")
    assert (cfg.n_vertical, cfg.d_min, cfg.d_max, cfg.n_ground, cfg.h_min, cfg.h_max) == (49, 2.0, 300.0, 14, 1.0, 2.0)
    return cfg


def own_grid(case: dict) -> torch.Tensor | None:
    """Our grid for the case kinds we construct ourselves (None: take the golden grid)."""
    if case["kind"] == "full":
        return rectify.full_grid(1, case["height"], case["width"], dtype=torch.float64)
    if case["kind"] == "resize_crop":
        g = rectify.crop_grid(
            case["resized_h"], case["resized_w"], case["x0"], case["y0"], case["height"], case["width"]
        )
        return g[None].double()
    return None


@pytest.mark.parametrize("dtype,rtol", [(torch.float64, 1e-8), (torch.float32, 2e-5)])
def test_plane_maps_match_golden(dtype: torch.dtype, rtol: float) -> None:
    cfg = cfg_of()
    for c in cases():
        case = c["case"]
        grid = torch.from_numpy(arr(c["grid"]))[None].to(dtype)
        mine = own_grid(case)
        if mine is not None:
            np.testing.assert_allclose(mine[0].numpy(), arr(c["grid"]), rtol=0, atol=1e-7, err_msg=case["name"])
        res = torch.tensor(case["residual"], dtype=dtype)[None]
        np.testing.assert_allclose(
            planes.vertical_disparities(cfg, res)[0].numpy(), arr(c["vertical_disparity_px"]), rtol=rtol
        )
        np.testing.assert_allclose(planes.ground_heights(cfg, res)[0].numpy(), arr(c["ground_height_m"]), rtol=rtol)
        disp, mask = planes.plane_maps(cfg, res, grid, case["width"])
        np.testing.assert_array_equal(mask[0].numpy(), arr(c["mask"]), err_msg=case["name"])
        np.testing.assert_allclose(disp[0].numpy(), arr(c["disp"]), rtol=rtol, atol=1e-9, err_msg=case["name"])


def test_crop_quantities_and_rc_match_golden() -> None:
    for c in cases():
        grid = torch.from_numpy(arr(c["grid"]))[None]
        assert rectify.crop_scale(grid).item() == pytest.approx(c["fs"], abs=1e-8)
        gx0, gy0 = rectify.crop_centre(grid)
        assert gx0.item() == pytest.approx(c["gx0"], abs=1e-8)
        assert gy0.item() == pytest.approx(c["gy0"], abs=1e-8)
        np.testing.assert_allclose(rectify.rc_matrix(grid)[0].numpy(), arr(c["rc"]), atol=1e-8)


def test_resize_crop_case_has_fs_below_one() -> None:
    c = next(c for c in cases() if c["case"]["kind"] == "resize_crop")
    case = c["case"]
    g = own_grid(case)
    assert g is not None
    # the crop covers (w-1)/(resized_w-1) of the original width
    assert rectify.crop_scale(g).item() == pytest.approx((case["width"] - 1) / (case["resized_w"] - 1))
    assert c["fs"] < 1.0


def test_ground_disparity_scales_with_inverse_fs() -> None:
    cfg = cfg_of()
    full = rectify.full_grid(1, 6, 8, dtype=torch.float64)
    half = full.clone()
    half[:, 0] *= 0.5  # same rows, half the width fraction: f_s = 0.5
    res = torch.zeros(1, 63, dtype=torch.float64)
    d1, _ = planes.plane_maps(cfg, res, full, 8)
    d2, _ = planes.plane_maps(cfg, res, half, 8)
    np.testing.assert_allclose(d2[0, 49:].numpy(), 2.0 * d1[0, 49:].numpy(), rtol=1e-12)
    np.testing.assert_allclose(d2[0, :49].numpy(), d1[0, :49].numpy())
    # bottom row of the full frame: d = B f_x W gy / (2 f_y h) with gy = 1, h = 1 m
    assert d1[0, 49, -1, 0].item() == pytest.approx(0.54 * 0.58 * 8 / (2 * 1.92 * 1.0))


def test_vertical_only_ablation_has_no_ground_planes() -> None:
    cfg = Config.preset("tiny").override(["planes=vertical-only"])
    assert cfg.n_planes == 49
    disp, mask = planes.plane_maps(cfg, torch.zeros(2, 49), rectify.full_grid(2, 4, 6), 6)
    assert disp.shape == (2, 49, 4, 6) and bool((mask == 1).all())


def test_flip_grid_mirrors_the_crop() -> None:
    g = rectify.crop_grid(12, 20, 5, 4, 6, 8)[None]
    f = rectify.flip_grid(g)
    assert rectify.crop_scale(f).item() == pytest.approx(rectify.crop_scale(g).item())
    gx0, gy0 = rectify.crop_centre(g)
    fx0, fy0 = rectify.crop_centre(f)
    assert fx0.item() == pytest.approx(-gx0.item()) and fy0.item() == pytest.approx(gy0.item())
