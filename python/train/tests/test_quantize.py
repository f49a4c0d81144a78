"""int8 static quantisation (planedepth_train.quantize; the deprecated export --quantize int8): weight folding,
the accuracy scores on an analytic case, metadata of a quantised export, and that the quantised
model runs through `planedepth infer` close to the float one."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
import onnx
import pytest
import torch
from PIL import Image

from planedepth_train import export, quantize

S = 64  # network input 64x64


def write_world(root: Path, n: int = 3, w: int = 96, h: int = 48) -> Path:
    """A minimal synthetic-world layout: left images, constant 10 m GT depth, ground = lower half."""
    rng = np.random.default_rng(0)
    for split, drive in (("train", 1), ("test", 2)):
        folder = f"2030_01_01/2030_01_01_drive_{drive:04d}_sync"
        for f in range(n):
            name = f"{f:010d}.png"
            for sub, arr in (
                ("image_02/data", (rng.random((h, w, 3)) * 255).astype(np.uint8)),
                ("proj_depth/groundtruth/image_02", np.full((h, w), 2560, np.uint16)),
                (
                    "ground_mask/image_02",
                    np.where(np.arange(h)[:, None] >= h // 2, 255, 0).repeat(w, 1).astype(np.uint8),
                ),
            ):
                d = root / folder / sub
                d.mkdir(parents=True, exist_ok=True)
                Image.fromarray(arr).save(d / name)
        (root / "splits").mkdir(exist_ok=True)
        (root / "splits" / f"{split}_files.txt").write_text("".join(f"{folder} {f} l\n" for f in range(n)))
    return root


@pytest.fixture(scope="module")
def models(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, Path]:
    torch.set_num_threads(1)
    d = tmp_path_factory.mktemp("quant")
    world = write_world(d / "world")
    flt, q = d / "float.onnx", d / "int8.onnx"
    base = ["--random-init", "tiny", "--seed", "3", "--width", str(S), "--height", str(S)]
    assert export.main([*base, "--out", str(flt)]) == 0
    # the deprecated export --quantize int8 is export + this call (one export keeps the test short)
    assert (
        quantize.main(
            [
                "--model",
                str(flt),
                "--out",
                str(q),
                "--world",
                str(world),
                "--calib-frames",
                "2",
                "--test-frames",
                "2",
                "--threads",
                "1",
            ]
        )
        == 0
    )
    return flt, q, world


def test_deprecated_export_quantize_warns_and_quantizes_the_export(tmp_path: Path, monkeypatch, capsys) -> None:
    calls = []

    def fake_quantize(src: Path, out: Path, qc: quantize.QuantizeConfig, threads: int = 0) -> dict:
        calls.append((onnx.load(str(src)).metadata_props, qc))
        out.write_bytes(src.read_bytes())
        return {k: {"abs_rel": 0.25, "ground_iou": 0.5} for k in ("float", "int8")} | {
            "abs_rel_delta": 0.0,
            "ground_iou_delta": 0.0,
            "test_frames": 3,
            "calibration_frames": 5,
            "float_nodes": [],
        }

    monkeypatch.setattr(quantize, "quantize_model", fake_quantize)
    out = tmp_path / "m.onnx"
    args = ["--random-init", "tiny", "--width", str(S), "--height", str(S), "--out", str(out)]
    assert export.main([*args, "--quantize", "int8", "--calib-frames", "5", "--test-frames", "3"]) == 0
    err = capsys.readouterr().err
    assert "deprecated" in err and "python -m planedepth_train.quantize" in err
    ((props, qc),) = calls
    assert {p.key: p.value for p in props}["planedepth.variant"] == "fp32"  # the verified float export
    assert (qc.calib_frames, qc.test_frames) == (5, 3) and out.is_file()


def test_float_weights_undoes_weight_compression() -> None:
    w = np.random.default_rng(1).normal(size=(8, 4, 3, 3)).astype(np.float32)
    q, s = export._quantize_int8(w)
    node = onnx.helper.make_node("DequantizeLinear", ["w_q", "w_s", "w_z"], ["w"], axis=0)
    conv = onnx.helper.make_node("Conv", ["x", "w"], ["y"])
    graph = onnx.helper.make_graph(
        [node, conv],
        "g",
        [onnx.helper.make_tensor_value_info("x", onnx.TensorProto.FLOAT, [1, 4, 5, 5])],
        [onnx.helper.make_tensor_value_info("y", onnx.TensorProto.FLOAT, None)],
        [
            onnx.numpy_helper.from_array(q, "w_q"),
            onnx.numpy_helper.from_array(s, "w_s"),
            onnx.numpy_helper.from_array(np.zeros(8, np.int8), "w_z"),
        ],
    )
    model = onnx.helper.make_model(graph)
    assert quantize.float_weights(model) == 1
    assert [n.op_type for n in model.graph.node] == ["Conv"]
    (init,) = model.graph.initializer
    np.testing.assert_array_equal(onnx.numpy_helper.to_array(init), q.astype(np.float32) * s[:, None, None, None])
    assert np.abs(onnx.numpy_helper.to_array(init) - w).max() <= s.max() / 2 + 1e-7


def test_quantised_export_metadata_and_graph(models) -> None:
    flt, q, _ = models
    fm = {p.key: p.value for p in onnx.load(str(flt)).metadata_props}
    proto = onnx.load(str(q))
    qm = {p.key: p.value for p in proto.metadata_props}
    assert fm["planedepth.variant"] == "fp32" and qm["planedepth.variant"] == "int8-qdq"
    for k, v in fm.items():
        if k != "planedepth.variant":
            assert qm[k] == v, k
    acc = json.loads(qm["planedepth.accuracy_json"])
    assert acc["test_frames"] == 2 and acc["calibration_frames"] == 2
    assert float(qm["planedepth.abs_rel_delta"]) == pytest.approx(
        acc["int8"]["abs_rel"] - acc["float"]["abs_rel"], abs=1e-6
    )
    assert float(qm["planedepth.ground_iou_delta"]) == pytest.approx(
        acc["int8"]["ground_iou"] - acc["float"]["ground_iou"], abs=1e-6
    )
    ops = [n.op_type for n in proto.graph.node]
    assert ops.count("QuantizeLinear") > 10 and ops.count("DequantizeLinear") > 20
    # The heads' last convolutions stay float: their weights are float initializers.
    inits = {i.name: i.data_type for i in proto.graph.initializer}
    heads = [n for n in proto.graph.node if n.name in quantize.head_nodes(proto) and n.op_type == "Conv"]
    assert len(heads) == 3 and all(inits.get(n.input[1]) == onnx.TensorProto.FLOAT for n in heads)


def test_quantised_model_through_infer_close_to_float(models, planedepth_bin: Path, tmp_path: Path) -> None:
    flt, q, world = models
    frames = sorted((world / "2030_01_01").glob("*/image_02/data/*.png"))[:2]
    depth = {}
    for name, m in (("float", flt), ("int8", q)):
        out = tmp_path / name
        cmd = [
            str(planedepth_bin),
            "infer",
            *map(str, frames),
            "--out",
            str(out),
            "--model",
            str(m),
            "--outputs",
            "depth-npy",
            "--threads",
            "1",
            "--timings",
            str(tmp_path / f"{name}.json"),
        ]
        r = subprocess.run(cmd, capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
        depth[name] = [np.load(out / f"{f.stem}_depth.npy") for f in frames]
        t = json.loads((tmp_path / f"{name}.json").read_text())
        assert t["images"] == 2 and t["variant"] == ("int8-qdq" if name == "int8" else "fp32")
        assert set(t["stages"]) == {"decode", "resize", "batch", "network", "compose", "encode", "write"}
        assert 0 < t["network_wall_s"] <= t["wall_s"]
    for a, b in zip(depth["float"], depth["int8"]):
        rel = np.abs(a - b) / a
        # int8 activations of a random network: measured 9e-5 median, 5e-4 worst pixel; 10x margin.
        print(f"int8 vs float depth: median rel {np.median(rel):.2e}, max {rel.max():.2e}")
        assert a.shape == (48, 96) and np.median(rel) < 1e-3 and rel.max() < 5e-3, (np.median(rel), rel.max())
