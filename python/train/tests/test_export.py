"""ONNX export: graph inputs/outputs and dynamic batch, metadata_props, self-verification that
catches a wrong graph, and int8 weight compression."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import onnx
import onnxruntime as ort
import pytest
import torch

from planedepth_train import export
from planedepth_train.rectify import full_grid

W, H = 128, 64


@pytest.fixture(scope="module")
def exported(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, torch.nn.Module]:
    torch.set_num_threads(1)
    out = tmp_path_factory.mktemp("export") / "m.onnx"
    assert (
        export.main(["--random-init", "tiny", "--seed", "4", "--out", str(out), "--width", str(W), "--height", str(H)])
        == 0
    )
    model, _, _, _ = export.load(export.parse_args(["--random-init", "tiny", "--seed", "4", "--out", "x"]))
    return out, model


def test_graph_metadata_and_dynamic_batch(exported) -> None:
    path, model = exported
    proto = onnx.load(str(path))
    meta = {p.key: p.value for p in proto.metadata_props}
    expected = {
        "format": "1",
        "n_vertical": "49",
        "n_ground": "14",
        "d_min": "2.0",
        "d_max": "300.0",
        "h_min": "1.0",
        "h_max": "2.0",
        "width": "128",
        "height": "64",
        "baseline_m": "0.54",
        "fx_norm": "0.58",
        "config": "tiny",
        "stage": "0",
        "step": "0",
    }
    for k, v in expected.items():
        assert meta[f"planedepth.{k}"] == v, k
    assert "0.45" in meta["planedepth.normalisation"] and meta["planedepth.version"]
    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    assert [i.name for i in sess.get_inputs()] == ["image", "grid"]
    assert [o.name for o in sess.get_outputs()] == ["logits", "sigma", "residual"]
    for b in (1, 3):
        image = torch.rand(b, 3, H, W, generator=torch.Generator().manual_seed(b))
        grid = full_grid(b, H, W)
        got = sess.run(None, {"image": image.numpy(), "grid": grid.numpy()})
        with torch.no_grad():
            ref = model(image, grid)
        assert got[0].shape == (b, 63, H, W) and got[2].shape == (b, 63)
        for g, r in zip(got, ref):
            np.testing.assert_allclose(g, r.numpy(), atol=1e-4)
        assert got[1].min() >= 0.01 and got[1].max() <= 1.0 and np.abs(got[2]).max() < 0.5


def test_verification_catches_a_wrong_graph(exported, tmp_path: Path) -> None:
    path, model = exported
    assert export.verify(model, path, W, H, tol=1e-4) < 1e-4
    proto = onnx.load(str(path))
    init = next(i for i in proto.graph.initializer if onnx.numpy_helper.to_array(i).ndim == 4)
    arr = onnx.numpy_helper.to_array(init) + 0.05
    init.CopyFrom(onnx.numpy_helper.from_array(arr.astype(np.float32), init.name))
    bad = tmp_path / "bad.onnx"
    onnx.save(proto, str(bad))
    with pytest.raises(export.VerifyError, match="differs from torch.*--tol"):
        export.verify(model, bad, W, H, tol=1e-4)


def test_int8_compression_is_smaller_and_close(exported, tmp_path: Path) -> None:
    path, model = exported
    proto = onnx.load(str(path))
    n = export.compress_onnx_int8(proto)
    assert n > 10
    small = tmp_path / "small.onnx"
    onnx.save(proto, str(small))
    assert small.stat().st_size < 0.35 * path.stat().st_size
    diff = export.verify(model, small, W, H, tol=0.1)
    assert 1e-6 < diff < 0.1  # int8 weights change the numbers a little, not a lot
