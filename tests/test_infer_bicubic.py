"""The committed bicubic golden vectors (read by crates/planedepth-core/tests/bicubic_golden.rs)
still equal PyTorch's F.interpolate(bicubic, align_corners=True) + clamp, the training loader's
resize, so the Rust resize stays pinned to torch."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch

from tests.fixtures.infer.make_bicubic_golden import cases

FIX = Path(__file__).resolve().parent / "fixtures" / "infer"


def test_golden_equals_torch() -> None:
    torch.set_num_threads(1)
    stored = json.loads((FIX / "bicubic_golden.json").read_text())["cases"]
    fresh = cases()
    assert len(stored) == len(fresh) == 5
    for s, f in zip(stored, fresh):
        assert s["shape"] == f["shape"]
        np.testing.assert_allclose(s["src"], f["src"], atol=0)
        np.testing.assert_allclose(s["raw"], f["raw"], atol=1e-6)
        np.testing.assert_allclose(s["clamped"], f["clamped"], atol=1e-6)
    # The overshoot that the clamp removes is really there.
    assert max(max(c["raw"]) for c in stored) > 1.0
