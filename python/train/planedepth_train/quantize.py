"""int8 static quantisation (QDQ) of an exported PlaneDepth model, calibrated on synthetic frames,
with its accuracy measured against the float model it came from.

    python -m planedepth_train.quantize --model MODEL.onnx --out MODEL-int8.onnx [--world DIR]
        [--calib-frames 16] [--test-frames 8] [--method minmax|percentile] [--quantize-heads]

(also reached through ``python -m planedepth_train.export ... --quantize int8``). Steps:

1. weights stored as int8 + ``DequantizeLinear`` (``export --compress int8``) are folded back to
   float, so any export can be the source;
2. ``onnxruntime.quantization.quantize_static`` with a calibration reader over the left images of
   the synthetic world's train split (resized with the training loader's bicubic resize):
   QDQ format, uint8 activations, per-output-channel int8 weights (the U8S8 form ONNX Runtime's
   CPU kernels run with AVX-512 VNNI / AMX). The three heads' last convolutions (logits, sigma,
   residual) stay float unless ``--quantize-heads``;
3. both models run on the world's test split through `planedepth_train.predict` (official
   composition, depth from the exported config's baseline); Abs Rel (the `planedepth eval`
   protocol against the exact synthetic GT) and ground IoU (probability > 0.5 vs GT
   road/sidewalk/terrain, pooled over the frames) of each, and their differences, go into the
   model's ``planedepth.*`` metadata
   (``variant``, ``accuracy_json``, ``abs_rel_delta``, ``ground_iou_delta``).

Without ``--world`` a small world is generated with ``planedepth_train.synth`` in a temporary
directory (seeded: the same options give the same calibration).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from collections.abc import Iterator
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import onnx
from onnx import numpy_helper
from PIL import Image

from .config import Config
from .data import SIDES, image_path, load_depth_png, load_image, read_split, resize_image
from .metrics import abs_rel, ground_counts, mean_score
from .predict import predict, session_config
from .rectify import full_grid


@dataclass
class QuantizeConfig:
    """Options of one int8 quantisation (all overridable on the command line)."""

    calib_frames: int = 16
    test_frames: int = 8
    world: str = ""
    seed: int = 0
    method: str = "minmax"
    quantize_heads: bool = False
    world_width: int = 1242
    world_height: int = 375


@dataclass(frozen=True)
class Frame:
    """One synthetic frame: the left image, its exact depth and ground mask."""

    image: Path
    depth: Path
    ground: Path


def float_weights(model: onnx.ModelProto) -> int:
    """Folds `DequantizeLinear` nodes of constant initializers (``export --compress int8``)
    back into float32 initializers, in place; returns how many were folded."""
    inits = {i.name: i for i in model.graph.initializer}
    keep, folded, used = [], 0, set()
    for node in model.graph.node:
        if node.op_type == "DequantizeLinear" and all(i in inits for i in node.input if i):
            q = numpy_helper.to_array(inits[node.input[0]]).astype(np.float32)
            s = numpy_helper.to_array(inits[node.input[1]]).astype(np.float32)
            z = numpy_helper.to_array(inits[node.input[2]]).astype(np.float32) if len(node.input) > 2 else 0.0
            axis = next((a.i for a in node.attribute if a.name == "axis"), 1)
            if np.ndim(s) == 1:
                shape = [1] * q.ndim
                shape[axis] = -1
                s, z = s.reshape(shape), np.reshape(z, shape) if np.ndim(z) == 1 else z
            model.graph.initializer.append(numpy_helper.from_array(((q - z) * s).astype(np.float32), node.output[0]))
            used.update(node.input)
            folded += 1
        else:
            keep.append(node)
    del model.graph.node[:]
    model.graph.node.extend(keep)
    still = {i for n in keep for i in n.input}
    live = [i for i in model.graph.initializer if i.name not in used or i.name in still]
    del model.graph.initializer[:]
    model.graph.initializer.extend(live)
    return folded


def head_nodes(model: onnx.ModelProto) -> list[str]:
    """Names of the nodes from each graph output back to (and including) its last Conv: the
    heads' final layers with their sigmoid / clamp / reshape, kept in float so that logits, sigma
    and residual are not rounded to 8 bits."""
    producer = {o: n for n in model.graph.node for o in n.output}
    names: list[str] = []
    for out in model.graph.output:
        node = producer.get(out.name)
        while node is not None:
            if node.name not in names:
                names.append(node.name)
            if node.op_type == "Conv":
                break
            node = next((producer[i] for i in node.input if i in producer), None)
    return names


def world_frames(root: Path, split: str, n: int) -> list[Frame]:
    """The first `n` frames of `splits/<split>_files.txt` of a synthetic world (left camera)."""
    lines = read_split(root / "splits" / f"{split}_files.txt")
    out = []
    for line in lines[:n]:
        base = root / line.folder
        name = f"{line.frame:010d}.png"
        out.append(
            Frame(
                image_path(root, line, "l"),
                base / "proj_depth" / "groundtruth" / SIDES["l"] / name,
                base / "ground_mask" / SIDES["l"] / name,
            )
        )
    if not out:
        raise ValueError(f"{root}: split {split} has no frames")
    return out


def make_world(out: Path, qc: QuantizeConfig) -> Path:
    """A small synthetic world: one train drive (calibration) and one test drive."""
    from .synth.config import parse_args
    from .synth.world import generate

    frames = max(qc.calib_frames, qc.test_frames) + 2  # the first and last frame are never listed
    generate(
        parse_args(
            [
                "--out",
                str(out),
                "--drives",
                "2",
                "--test-drives",
                "1",
                "--frames",
                str(frames),
                "--seed",
                str(qc.seed),
                "--lidar",
                "none",
                "--val-fraction",
                "0",
                "--width",
                str(qc.world_width),
                "--height",
                str(qc.world_height),
            ]
        )
    )
    return out


def net_input(frame: Frame, width: int, height: int) -> dict[str, np.ndarray]:
    """ONNX feeds of one frame: the loader-resized image and the full grid."""
    img = resize_image(load_image(frame.image)[None], height, width)
    return {"image": img.numpy(), "grid": full_grid(1, height, width).numpy()}


def frame_scores(sess: Any, cfg: Config, frame: Frame) -> tuple[float | None, int, int]:
    """(Abs Rel or None, ground intersection, ground union) of one frame against the exact GT."""
    gt = load_depth_png(frame.depth)
    pred = predict(sess, cfg, load_image(frame.image), gt.shape)
    with Image.open(frame.ground) as im:
        gt_ground = np.asarray(im) > 0
    return (abs_rel(gt, pred.depth), *ground_counts(pred.ground, gt_ground))


def accuracy(models: dict[str, Path], frames: list[Frame], threads: int = 0) -> dict[str, dict[str, float]]:
    """Abs Rel and ground IoU of each model on `frames` (`predict.predict`, official composition)."""
    import onnxruntime as ort

    result: dict[str, dict[str, float]] = {}
    for name, path in models.items():
        opts = ort.SessionOptions()
        if threads:
            opts.intra_op_num_threads = threads
        sess = ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
        cfg = session_config(sess)
        rel: list[float | None] = []
        inter = union = 0
        for fr in frames:
            a, i, u = frame_scores(sess, cfg, fr)
            rel.append(a)
            inter, union = inter + i, union + u
        mean = mean_score(rel)
        if mean is None:
            raise ValueError("no test frame has a ground-truth pixel inside the evaluation mask")
        result[name] = {"abs_rel": mean, "ground_iou": inter / union if union else 1.0}
    return result


class SynthCalibration:
    """`CalibrationDataReader` over synthetic frames (one frame per call, batch 1)."""

    def __init__(self, frames: list[Frame], width: int, height: int) -> None:
        self.items: Iterator[dict[str, np.ndarray]] = (net_input(f, width, height) for f in frames)

    def get_next(self) -> dict[str, np.ndarray] | None:
        return next(self.items, None)


def quantize_file(src: Path, dst: Path, frames: list[Frame], qc: QuantizeConfig) -> list[str]:
    """QDQ int8 model `dst` from the float (or weight-compressed) export `src`; returns the
    names of the nodes kept in float."""
    from onnxruntime.quantization import (
        CalibrationDataReader,
        CalibrationMethod,
        QuantFormat,
        QuantType,
        quantize_static,
    )
    from onnxruntime.quantization.shape_inference import quant_pre_process

    proto = onnx.load(str(src))
    float_weights(proto)
    width = int(next(p.value for p in proto.metadata_props if p.key == "planedepth.width"))
    height = int(next(p.value for p in proto.metadata_props if p.key == "planedepth.height"))
    exclude = [] if qc.quantize_heads else head_nodes(proto)
    with tempfile.TemporaryDirectory(dir=dst.parent, prefix=f".{dst.name}.") as tmp:
        flt, pre = Path(tmp) / "float.onnx", Path(tmp) / "pre.onnx"
        onnx.save(proto, str(flt))
        quant_pre_process(str(flt), str(pre), skip_symbolic_shape=True)
        reader = type("Reader", (SynthCalibration, CalibrationDataReader), {})(frames, width, height)
        method = {"minmax": CalibrationMethod.MinMax, "percentile": CalibrationMethod.Percentile}[qc.method]
        quantize_static(
            str(pre),
            str(dst),
            reader,
            quant_format=QuantFormat.QDQ,
            per_channel=True,
            activation_type=QuantType.QUInt8,
            weight_type=QuantType.QInt8,
            calibrate_method=method,
            nodes_to_exclude=exclude,
        )
    return exclude


def set_metadata(path: Path, props: dict[str, str]) -> None:
    """Replaces the `planedepth.*` metadata of `path` by `props` (atomic rewrite)."""
    proto = onnx.load(str(path))
    del proto.metadata_props[:]
    for k, v in props.items():
        proto.metadata_props.append(onnx.StringStringEntryProto(key=k, value=v))
    tmp = path.with_name(f".{path.name}.meta")
    onnx.save(proto, str(tmp))
    os.replace(tmp, path)


def quantize_model(src: Path, out: Path, qc: QuantizeConfig, threads: int = 0) -> dict[str, Any]:
    """The whole job: calibrate, quantise, measure against `src`, write `out` with metadata."""
    src_meta = {p.key: p.value for p in onnx.load(str(src), load_external_data=False).metadata_props}
    if "planedepth.width" not in src_meta:
        raise ValueError(f"{src} has no planedepth.* metadata: export it with python -m planedepth_train.export")
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="planedepth-quant-") as tmp:
        root = Path(qc.world) if qc.world else make_world(Path(tmp) / "world", qc)
        calib = world_frames(root, "train", qc.calib_frames)
        test = world_frames(root, "test", qc.test_frames)
        staged = out.with_name(f".{out.name}.int8")
        kept = quantize_file(src, staged, calib, qc)
        set_metadata(staged, src_meta)
        scores = accuracy({"float": src, "int8": staged}, test, threads)
    report = {
        "variant": "int8-qdq",
        "source_model": src.name,
        "float": scores["float"],
        "int8": scores["int8"],
        "abs_rel_delta": scores["int8"]["abs_rel"] - scores["float"]["abs_rel"],
        "ground_iou_delta": scores["int8"]["ground_iou"] - scores["float"]["ground_iou"],
        "test_frames": len(test),
        "calibration_frames": len(calib),
        "world": "given" if qc.world else "generated",
        "float_nodes": kept,
        "options": asdict(qc),
    }
    meta = {
        **src_meta,
        "planedepth.variant": "int8-qdq",
        "planedepth.quantization": "static QDQ: uint8 activations, per-channel int8 weights, "
        f"{qc.method} calibration on {len(calib)} synthetic frames; float: {', '.join(kept) or 'none'}",
        "planedepth.abs_rel_delta": f"{report['abs_rel_delta']:.6f}",
        "planedepth.ground_iou_delta": f"{report['ground_iou_delta']:.6f}",
        "planedepth.accuracy_json": json.dumps(
            {k: report[k] for k in ("float", "int8", "test_frames", "calibration_frames")}
        ),
    }
    set_metadata(staged, meta)
    os.replace(staged, out)
    return report


def parse_args(argv: list[str] | None = None) -> tuple[argparse.Namespace, QuantizeConfig]:
    p = argparse.ArgumentParser(prog="python -m planedepth_train.quantize", description=__doc__.split("\n")[0])
    p.add_argument("--model", required=True, help="exported PlaneDepth model (float or --compress int8)")
    p.add_argument("--out", required=True, help="output .onnx (int8 QDQ)")
    p.add_argument("--threads", type=int, default=0, help="onnxruntime threads for the accuracy runs (0 = all)")
    d = QuantizeConfig()
    p.add_argument("--world", default=d.world, help="synthetic world (planedepth_train.synth); default: generate")
    p.add_argument("--calib-frames", type=int, default=d.calib_frames, help="calibration frames (train split)")
    p.add_argument("--test-frames", type=int, default=d.test_frames, help="accuracy frames (test split)")
    p.add_argument("--seed", type=int, default=d.seed, help="seed of the generated world")
    p.add_argument("--method", choices=["minmax", "percentile"], default=d.method, help="calibration method")
    p.add_argument("--quantize-heads", action="store_true", help="also quantise the heads' last convolutions")
    p.add_argument("--world-width", type=int, default=d.world_width, help="generated world's image width")
    p.add_argument("--world-height", type=int, default=d.world_height, help="generated world's image height")
    a = p.parse_args(argv)
    qc = QuantizeConfig(
        a.calib_frames, a.test_frames, a.world, a.seed, a.method, a.quantize_heads, a.world_width, a.world_height
    )
    return a, qc


def print_report(r: dict[str, Any]) -> None:
    """One line per model and the deltas."""
    for k in ("float", "int8"):
        print(f"{k:6} abs_rel {r[k]['abs_rel']:.5f}  ground IoU {r[k]['ground_iou']:.5f}")
    print(
        f"delta  abs_rel {r['abs_rel_delta']:+.5f}  ground IoU {r['ground_iou_delta']:+.5f} "
        f"({r['test_frames']} test frames, {r['calibration_frames']} calibration frames, "
        f"float nodes: {', '.join(r['float_nodes']) or 'none'})"
    )


def main(argv: list[str] | None = None) -> int:
    args, qc = parse_args(argv)
    src, out = Path(args.model), Path(args.out)
    if not src.is_file():
        print(f"error: model {src} does not exist", file=sys.stderr)
        return 2
    try:
        report = quantize_model(src, out, qc, args.threads)
    except (ValueError, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    print_report(report)
    print(f"wrote {out} ({out.stat().st_size / 1e6:.1f} MB)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
