"""Composition pinned to tests/golden/composition.json (official rule and paper density)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from planedepth_train import mixture, planes, rectify
from planedepth_train.config import Config

torch.set_num_threads(1)
GOLDEN = Path(__file__).resolve().parents[3] / "tests" / "golden" / "composition.json"


def arr(d: dict) -> np.ndarray:
    return np.asarray(d["data"], dtype=np.float64).reshape(d["shape"])


def cases() -> list[dict]:
    assert GOLDEN.is_file(), f"{GOLDEN} is missing: run tests/golden/reference.py"
    return json.loads(GOLDEN.read_text())["cases"]


def grid_of(case: dict) -> torch.Tensor:
    h, w = case["height"], case["width"]
    if case["kind"] == "full":
        return rectify.full_grid(1, h, w, dtype=torch.float64)
    assert case["kind"] == "crop"
    fs, gx0, gy0 = case["fs"], case["gx0"], case["gy0"]
    xs = torch.linspace(gx0 - fs, gx0 + fs, w, dtype=torch.float64)
    ys = torch.linspace(gy0 - fs, gy0 + fs, h, dtype=torch.float64)
    return torch.stack([xs.expand(h, w), ys[:, None].expand(h, w)])[None]


def inputs(c: dict, dtype: torch.dtype):
    case = c["case"]
    cfg = Config.preset("paper")
    res = torch.tensor(case["residual"], dtype=torch.float64)[None]
    disp, mask = planes.plane_maps(cfg, res, grid_of(case), case["width"])
    logits = torch.from_numpy(arr(c["logits"]))[None]
    sigma = torch.from_numpy(arr(c["sigma"]))[None]
    return [t.to(dtype) for t in (logits, sigma, disp, mask)], case


@pytest.mark.parametrize("dtype,rtol", [(torch.float64, 1e-7), (torch.float32, 1e-4)])
def test_official_composition_matches_golden(dtype: torch.dtype, rtol: float) -> None:
    n = 0
    for c in cases():
        if "official" not in c:
            continue
        (logits, sigma, disp, mask), case = inputs(c, dtype)
        d, w = mixture.compose_official(logits, sigma, disp, mask)
        g = c["official"]
        assert bool(torch.isfinite(d).all()), case["name"]
        np.testing.assert_allclose(d[0, 0].double().numpy(), arr(g["disp"]), rtol=rtol, err_msg=case["name"])
        np.testing.assert_allclose(
            w[0].double().numpy(), arr(g["weights"]), rtol=rtol, atol=1e-6 if dtype == torch.float32 else 1e-12
        )
        gp = mixture.ground_probability(w, 49)[0, 0].double().numpy()
        np.testing.assert_allclose(gp, arr(g["ground_prob"]), rtol=rtol, atol=1e-6 if dtype == torch.float32 else 1e-12)
        conf = mixture.max_mixture_probability(w)[0, 0].double().numpy()
        np.testing.assert_allclose(conf, arr(g["confidence"]), rtol=rtol)
        if dtype == torch.float64:
            np.testing.assert_array_equal(w[0].argmax(0).numpy(), arr(g["argmax"]).astype(np.int64))
        n += 1
    assert n >= 2


def test_paper_density_matches_golden() -> None:
    n = 0
    for c in cases():
        (logits, sigma, disp, mask), case = inputs(c, torch.float64)
        d, p = mixture.compose_paper(logits, sigma, disp, mask, case["width"])
        g = c["density"]
        np.testing.assert_allclose(d[0, 0].numpy(), arr(g["disp"]), rtol=1e-7, err_msg=case["name"])
        np.testing.assert_allclose(
            mixture.ground_probability(p, 49)[0, 0].numpy(), arr(g["ground_prob"]), rtol=1e-7, atol=1e-12
        )
        mmp = mixture.max_mixture_probability(p).mean().item()
        assert mmp == pytest.approx(g["mmp"], rel=1e-7)
        n += 1
    assert n >= 3


def test_one_hot_logits_select_their_plane() -> None:
    disp = torch.tensor([10.0, 20.0, 40.0]).view(1, 3, 1, 1).expand(1, 3, 2, 2)
    logits = torch.full((1, 3, 2, 2), -30.0)
    logits[:, 1] = 30.0
    sigma = torch.full_like(logits, 0.5)
    d, w = mixture.compose_official(logits, sigma, disp, torch.ones_like(disp))
    assert torch.allclose(d, torch.full_like(d, 20.0)) and torch.allclose(w.sum(1), torch.ones(1, 2, 2))
    # depth at W = 640: 0.54 * 0.58 * 640 / 20 m
    assert mixture.disp_to_depth(d, 640)[0, 0, 0, 0].item() == pytest.approx(0.54 * 0.58 * 640 / 20)
