"""The "w/o R_C" ablation (`rectify_planes=false`): ground planes built from the crop as if it were
an uncropped image (paper Sec. 3.3, Table npe_rc)."""

from __future__ import annotations

import torch

from planedepth_train.config import KITTI_FX_NORM, KITTI_FY_NORM, Config
from planedepth_train.losses import plane_grid
from planedepth_train.planes import plane_maps
from planedepth_train.rectify import crop_grid, full_grid


def _cfg(rectify: bool) -> Config:
    return Config.preset("tiny").override([f"rectify_planes={rectify}", "n_vertical=4", "n_ground=3"])


def test_default_rectifies() -> None:
    assert Config().rectify_planes is True


def test_plane_grid_is_crop_grid_or_full_grid() -> None:
    g = crop_grid(300, 900, 200, 150, 64, 192)[None]  # bottom-right part of a 900x300 resized frame
    assert torch.equal(plane_grid(g, _cfg(True)), g)
    assert torch.equal(plane_grid(g, _cfg(False)), full_grid(1, 64, 192))


def test_ground_disparity_with_and_without_rc() -> None:
    """Bottom crop row: rectified uses the original row g_y and f_s; unrectified uses g_y = 1, f_s = 1."""
    g = crop_grid(300, 900, 200, 150, 64, 192)[None]
    res = torch.zeros(1, 7)
    h_cam = 1.0  # first ground plane: h_min
    for rectify in (True, False):
        cfg = _cfg(rectify)
        disp, _ = plane_maps(cfg, res, plane_grid(g, cfg), 192)
        gy = float(g[0, 1, -1, 0]) if rectify else 1.0
        fs = float((g[0, 0, 0, -1] - g[0, 0, 0, 0]) / 2) if rectify else 1.0
        depth = fs * h_cam * KITTI_FY_NORM / (gy / 2.0)
        want = cfg.baseline * KITTI_FX_NORM * 192 / depth
        assert abs(float(disp[0, 4, -1, 0]) - want) < 1e-4 * want
    # the two differ for this crop (it is not centred on the horizon)
    d_rc, _ = plane_maps(_cfg(True), res, g, 192)
    d_no, _ = plane_maps(_cfg(False), res, full_grid(1, 64, 192), 192)
    assert not torch.allclose(d_rc[:, 4:], d_no[:, 4:])
