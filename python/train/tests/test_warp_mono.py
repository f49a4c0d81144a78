"""Per-plane homographies: golden analytic cases, golden R_C pose/plane rectification, and the
stereo special case (baseline pose -> exactly the disparity shift of `plane_maps`)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch

from planedepth_train import rectify
from planedepth_train import warp_mono as hw
from planedepth_train.config import Config
from planedepth_train.planes import plane_maps

torch.set_num_threads(1)
GOLDEN = Path(__file__).resolve().parents[3] / "tests" / "golden"


def arr(d: dict) -> torch.Tensor:
    return torch.tensor(np.asarray(d["data"], dtype=np.float64).reshape(d["shape"]))


def golden(name: str) -> list[dict]:
    path = GOLDEN / name
    assert path.is_file(), f"{path} is missing: run tests/golden/reference.py"
    return json.loads(path.read_text())["cases"]


def test_homography_matches_golden_analytic_cases() -> None:
    cases = golden("homography.json")
    assert len(cases) >= 3
    for c in cases:
        k, r, t, n = arr(c["k"])[None], arr(c["r"])[None], arr(c["t"])[None], arr(c["n"])[None, None]
        delta = torch.tensor([[float(c["delta"])]], dtype=torch.float64)
        h = hw.plane_homographies(k, r, t, n, delta)[0, 0]
        assert torch.allclose(h, arr(c["h"]), atol=1e-12), c
        pts = torch.tensor(c["points"], dtype=torch.float64)
        xy, valid = hw.map_points(k, r, t, n, delta, pts)
        for j, want in enumerate(c["mapped"]):
            if want is None:
                assert valid[0, 0, j] == 0, (c["points"][j], xy[0, 0, j])
            else:
                assert valid[0, 0, j] == 1
                assert torch.allclose(xy[0, 0, j], torch.tensor(want, dtype=torch.float64), atol=1e-9)
    # the golden set exercises both validity outcomes
    assert any(m is None for c in cases for m in c["mapped"])


def test_fronto_parallel_plane_under_translation_is_analytic() -> None:
    """Plane Z = 5 m, camera moves (0.3, -0.1, 0.5): x' = (fx X/Z... ) computed by hand."""
    k = hw.intrinsics(1, 64, 192, torch.zeros((), dtype=torch.float64))
    r = torch.eye(3, dtype=torch.float64)[None]
    t = torch.tensor([[0.3, -0.1, 0.5]], dtype=torch.float64)
    n = torch.tensor([[[0.0, 0.0, 1.0]]], dtype=torch.float64)
    delta = torch.tensor([[5.0]], dtype=torch.float64)
    pts = torch.tensor([[10.0, 5.0], [95.5, 31.5], [180.0, 60.0]], dtype=torch.float64)
    xy, valid = hw.map_points(k, r, t, n, delta, pts)
    fx, fy, cx, cy = float(k[0, 0, 0]), float(k[0, 1, 1]), float(k[0, 0, 2]), float(k[0, 1, 2])
    for j, (x, y) in enumerate(pts.tolist()):
        X, Y, Z = (x - cx) / fx * 5.0, (y - cy) / fy * 5.0, 5.0
        Xs, Ys, Zs = X + 0.3, Y - 0.1, Z + 0.5
        assert valid[0, 0, j] == 1
        assert math.isclose(float(xy[0, 0, j, 0]), fx * Xs / Zs + cx, abs_tol=1e-9)
        assert math.isclose(float(xy[0, 0, j, 1]), fy * Ys / Zs + cy, abs_tol=1e-9)
    # a plane behind the camera (delta < 0) is never valid
    _, v = hw.map_points(k, r, t, n, -delta, pts)
    assert v.sum() == 0


def test_rectified_pose_and_ground_plane_match_golden() -> None:
    cfg = Config.preset("paper")
    cases = golden("planes.json")
    crops = 0
    for c in cases:
        case = c["case"]
        grid = arr(c["grid"])[None]
        rc = rectify.rc_matrix(grid)
        assert torch.allclose(rc[0], arr(c["rc"]), atol=1e-9)
        p = c["pose"]
        r_rect, t_rect = hw.rectify_pose(arr(p["r"])[None], arr(p["t"])[None], rc)
        assert torch.allclose(r_rect[0], arr(p["r_rect"]), atol=1e-9), case["name"]
        assert torch.allclose(t_rect[0], arr(p["t_rect"]), atol=1e-9), case["name"]
        residual = torch.tensor(case["residual"], dtype=torch.float64)[None]
        n, delta = hw.plane_parameters(cfg, residual, rc, case["width"])
        nv = cfg.n_vertical
        assert torch.allclose(n[0, nv:], arr(c["ground_normal"]).expand(cfg.n_ground, 3), atol=1e-9)
        assert torch.allclose(delta[0, nv:], arr(c["ground_distance_m"]), atol=1e-9)
        assert torch.allclose(n[0, :nv], torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64).expand(nv, 3))
        crops += case["kind"] != "full"
    assert crops >= 1  # a real crop (R_C != I, t~ != t) is among the golden cases


@pytest.mark.parametrize("kind", ["full", "crop"])
def test_stereo_baseline_pose_gives_the_disparity_shift(kind: str) -> None:
    """With X_r = X_l - (B, 0, 0) every plane's homography is x -> x - d_i(x, y) on the rows where
    the plane is unmasked: the same geometry as the stereo warp (vertical AND ground planes)."""
    cfg = Config.preset("tiny").override(["n_vertical=5", "n_ground=4"])
    h, w = 64, 192
    if kind == "full":
        grid = rectify.full_grid(1, h, w, dtype=torch.float64)
    else:  # window of a frame resized by 2.5 x (equal x / y spans)
        fs, gx0, gy0 = 0.4, -0.3, 0.35
        gx = torch.linspace(gx0 - fs, gx0 + fs, w, dtype=torch.float64)
        gy = torch.linspace(gy0 - fs, gy0 + fs, h, dtype=torch.float64)
        grid = torch.stack([gx.view(1, w).expand(h, w), gy.view(h, 1).expand(h, w)])[None]
    residual = torch.linspace(-0.4, 0.4, cfg.n_planes, dtype=torch.float64)[None]
    disp, mask = plane_maps(cfg, residual, grid, w)
    rc = rectify.rc_matrix(grid)
    r, t = hw.rectify_pose(
        torch.eye(3, dtype=torch.float64)[None], torch.tensor([[-cfg.baseline, 0.0, 0.0]], dtype=torch.float64), rc
    )
    n, delta = hw.plane_parameters(cfg, residual, rc, w)
    xy, valid = hw.map_pixels(hw.intrinsics(1, h, w, grid), r, t, n, delta, h, w)
    xs = torch.arange(w, dtype=torch.float64).view(1, 1, 1, w)
    ys = torch.arange(h, dtype=torch.float64).view(1, 1, h, 1)
    on = mask > 0
    assert torch.equal(valid > 0, on)  # validity = ground rows below the horizon
    assert torch.allclose(xy[..., 0][on], (xs - disp)[on], atol=1e-7)
    assert torch.allclose(xy[..., 1][on], ys.expand_as(disp)[on], atol=1e-7)
