"""ONNX export of the PlaneDepth network (heads only; composition happens in planedepth-core).

    python -m planedepth_train.export --checkpoint CKPT --out MODEL.onnx [--width 640 --height 192]
    python -m planedepth_train.export --random-init tiny --out MODEL.onnx   # placeholder / tests
    python -m planedepth_train.export --official-weights DIR --out MODEL.onnx [--save-checkpoint CKPT]

``--official-weights`` imports a released PlaneDepth model (``DIR/encoder.pth``, ``DIR/depth.pth``,
optional ``DIR/../opt.json``; see official.py and docs/official-models.md); ``--save-checkpoint``
also writes it as a checkpoint of this project (for ``init_from`` and a stage-3 ``--teacher``).

The graph has inputs ``image`` [B,3,H,W] (RGB in [0,1]; (x-0.45)/0.225 happens inside) and
``grid`` [B,2,H,W] (normalised original-image coordinates, linspace(-1,1)); outputs ``logits``
[B,N,H,W] (raw, mask not applied), ``sigma`` [B,N,H,W] and ``residual`` [B,N]; the batch axis is
dynamic. ``metadata_props`` (keys ``planedepth.*``) carry the plane set, input size,
normalisation, the disparity/baseline convention and provenance; ``planedepth infer`` refuses a
model without them. The export verifies itself: onnxruntime vs torch on a batch of 2, per output
``max|diff| / max(1, max|torch|)`` printed, failure above ``--tol`` (1e-4: the fp32 noise of
the official HR network, 2.6e-5, with a margin; relative to the output's scale, because
official-scale logits of 20-30 alone give float differences above 1e-4).
``planedepth.variant`` names the numeric form (``fp32``, ``fp32-int8-weights``, ``int8-qdq``).

int8 static QDQ quantisation (calibrated on synthetic frames, with the measured accuracy delta
in its metadata) is the other entry point, run on an export: ``python -m
planedepth_train.quantize --model MODEL.onnx --out MODEL-int8.onnx`` (quantize.py). The older
``export --quantize int8`` still works (export, then that step) and says so on stderr.

``--compress int8`` (the export's one int8 flag) stores the large convolution weights as per-output-channel int8 with a
``DequantizeLinear`` (weights only; activations stay float32), about 4x smaller. The float graph is
verified at ``--tol`` first; the compressed one is then checked against torch at ``--compress-tol``.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import sys
import tempfile
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import onnx
import torch
from onnx import helper, numpy_helper
from torch import nn

from . import __version__
from .checkpoint import model_from_checkpoint, save_checkpoint, save_weights
from .config import KITTI_FX_NORM, KITTI_FY_NORM, Config
from .models import build_model
from .rectify import full_grid

#: Metadata layout version read by `planedepth infer` (crates/planedepth-cli/src/model_meta.rs).
METADATA_FORMAT = "1"
INPUTS = ("image", "grid")
OUTPUTS = ("logits", "sigma", "residual")


def metadata(
    cfg: Config, width: int, height: int, stage: Any, step: Any, source: str, extra: dict[str, str] | None = None
) -> dict[str, str]:
    """The ``planedepth.*`` metadata_props of an export (`extra`: further keys, unprefixed)."""
    props = {
        "format": METADATA_FORMAT,
        "n_vertical": cfg.n_vertical,
        "n_ground": cfg.n_ground_used,
        "n_side": 0,
        "d_min": cfg.d_min,
        "d_max": cfg.d_max,
        "h_min": cfg.h_min,
        "h_max": cfg.h_max,
        "width": width,
        "height": height,
        "input": "image [B,3,H,W] RGB in [0,1]; grid [B,2,H,W] normalised original-image x,y (linspace -1..1)",
        "normalisation": "(x - 0.45) / 0.225 inside the graph",
        "outputs": "logits [B,N,H,W] raw (mask not applied); sigma [B,N,H,W] in [0.01,1]; residual [B,N] in (-0.5,0.5)",
        "disparity": "vertical plane disparities are pixels at the network width; "
        "metric depth = baseline_m * fx_norm * width / disp / f_s",
        "baseline_m": cfg.baseline,
        "fx_norm": KITTI_FX_NORM,
        "fy_norm": KITTI_FY_NORM,
        "composition": "official (softmax of masked logits, weights pi/sigma, expectation in disparity)",
        "config": cfg.name,
        "config_json": json.dumps(cfg.to_dict(), sort_keys=True),
        "stage": stage,
        "step": step,
        "source": source,
        "version": __version__,
        **(extra or {}),
    }
    return {f"planedepth.{k}": str(v) for k, v in props.items()}


def _quantize_int8(w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Symmetric per-output-channel int8: (q [same shape], scale [out])."""
    flat = np.abs(w.reshape(w.shape[0], -1)).max(axis=1)
    scale = np.where(flat > 0, flat / 127.0, 1.0).astype(np.float32)
    q = np.clip(np.round(w / scale.reshape(-1, *([1] * (w.ndim - 1)))), -127, 127).astype(np.int8)
    return q, scale


def compress_onnx_int8(model: onnx.ModelProto, min_numel: int = 4096) -> int:
    """Replace large 4-D float initializers feeding Conv by int8 + DequantizeLinear."""
    conv_weights = {n.input[1] for n in model.graph.node if n.op_type == "Conv" and len(n.input) > 1}
    new_inits, new_nodes, n = [], [], 0
    for init in model.graph.initializer:
        arr = numpy_helper.to_array(init)
        if init.name in conv_weights and arr.dtype == np.float32 and arr.ndim == 4 and arr.size >= min_numel:
            q, s = _quantize_int8(arr)
            qn, sn, zn = f"{init.name}_q", f"{init.name}_scale", f"{init.name}_zero"
            new_inits += [
                numpy_helper.from_array(q, qn),
                numpy_helper.from_array(s, sn),
                numpy_helper.from_array(np.zeros(s.shape, np.int8), zn),
            ]
            new_nodes.append(helper.make_node("DequantizeLinear", [qn, sn, zn], [init.name], axis=0))
            n += 1
        else:
            new_inits.append(init)
    del model.graph.initializer[:]
    model.graph.initializer.extend(new_inits)
    for node in reversed(new_nodes):
        model.graph.node.insert(0, node)
    return n


def export_onnx(model: nn.Module, out: Path, width: int, height: int) -> None:
    """torch.onnx.export (dynamo, dynamic batch) of `model(image, grid)` to `out`."""
    image = torch.rand(2, 3, height, width)
    grid = full_grid(2, height, width)
    batch = torch.export.Dim("batch", min=1, max=1024)
    with warnings.catch_warnings(), contextlib.redirect_stdout(io.StringIO()):
        # torch.onnx's progress lines and its UserWarning about the (shared) batch axis name
        # say nothing to the user; the result is checked by `verify` instead
        warnings.simplefilter("ignore", UserWarning)
        torch.onnx.export(
            model,
            (image, grid),
            str(out),
            input_names=list(INPUTS),
            output_names=list(OUTPUTS),
            dynamic_shapes={"image": {0: batch}, "grid": {0: batch}},
            dynamo=True,
            optimize=True,
            verbose=False,
        )


class VerifyError(RuntimeError):
    """The exported graph does not reproduce torch within the tolerance (exit 1, no traceback)."""


#: onnxruntime vs torch, relative to the output scale, measured on the largest supported network
#: (official HR: ResNet-50 + DenseASPP at 1280x384, random weights, perturbed BatchNorm).
FP32_NOISE = 2.63e-05
#: `--tol`'s default: the measured fp32 noise with a margin (a wrong graph differs by >> 1e-2).
DEFAULT_TOL = 1e-4


def verify(model: nn.Module, path: Path, width: int, height: int, tol: float, seed: int = 0) -> float:
    """Max over the three outputs (batch 2) of ``max|ort - torch| / max(1, max|torch|)``, the
    difference relative to the output's scale; raises above tol."""
    import onnxruntime as ort

    g = torch.Generator().manual_seed(seed)
    image = torch.rand(2, 3, height, width, generator=g)
    grid = full_grid(2, height, width)
    with torch.no_grad():
        ref = [t.numpy() for t in model(image, grid)]
    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    got = sess.run(list(OUTPUTS), {"image": image.numpy(), "grid": grid.numpy()})
    diff, absolute, parts = 0.0, 0.0, []
    for name, r, o in zip(OUTPUTS, ref, got):
        if r.shape != o.shape:
            raise RuntimeError(f"{path}: output {name} has shape {o.shape}, torch gives {r.shape}")
        scale = max(1.0, float(np.abs(r).max()))
        err = float(np.abs(r - o).max())
        parts.append(f"{name} {err / scale:.3g} (scale {scale:.3g})")
        diff, absolute = max(diff, err / scale), max(absolute, err)
    print(
        f"verify: onnxruntime vs torch max abs diff {absolute:.3g}; relative to max(1, max|ref|): "
        f"{', '.join(parts)} (tolerance {tol:g})"
    )
    if not diff <= tol:
        raise VerifyError(
            f"{path}: onnxruntime differs from torch by {diff:.3g} of the output scale > {tol:g} "
            f"(--tol; fp32 noise of the largest network is about {FP32_NOISE:g})"
        )
    return diff


def load(args: argparse.Namespace) -> tuple[nn.Module, Config, dict[str, Any], str]:
    """(model.eval(), cfg, meta, source) from --checkpoint, --official-weights or --random-init.

    meta may hold "extra": further metadata keys (the official import's provenance)."""
    if args.official_weights:
        from .official import official_model

        model, imp = official_model(args.official_weights)
        folder = imp.folder.resolve()
        extra = {
            "official_folder": f"{folder.parent.name}/{folder.name}",
            "official_opt_json": "read" if imp.opt_json else "absent (official defaults)",
        }
        return model, imp.cfg, {"stage": imp.cfg.stage, "step": 0, "extra": extra}, "official"
    if args.checkpoint:
        model, cfg, meta = model_from_checkpoint(args.checkpoint)
        return model, cfg, meta, f"checkpoint {Path(args.checkpoint).name}"
    torch.manual_seed(args.seed)
    cfg = Config.preset(args.random_init).override(args.set)
    cfg.pretrained = ""
    return build_model(cfg).eval(), cfg, {"stage": 0, "step": 0}, f"random init (seed {args.seed})"


def training_data(args: argparse.Namespace, meta: dict[str, Any]) -> str:
    """`planedepth.training_data`: "synthetic", "kitti" (the released official models),
    "none" (random init) or "unknown" (a checkpoint that does not say); `planedepth infer`
    warns on "synthetic"."""
    if args.official_weights:
        return "kitti"
    if args.random_init:
        return "none"
    return str(meta.get("training_data") or "unknown")


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m planedepth_train.export", description=__doc__.split("\n")[0])
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--checkpoint", help="planedepth_train checkpoint (.pt)")
    src.add_argument("--random-init", metavar="PRESET", help="untrained network of a preset (tests, placeholders)")
    src.add_argument(
        "--official-weights",
        metavar="DIR",
        help="released PlaneDepth folder with encoder.pth and depth.pth (opt.json read from DIR/..)",
    )
    p.add_argument(
        "--save-checkpoint",
        metavar="CKPT",
        default="",
        help="with --official-weights: also write the import as a planedepth_train checkpoint",
    )
    p.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE", help="config overrides (with --random-init)")
    p.add_argument("--seed", type=int, default=0, help="seed of --random-init")
    p.add_argument("--out", required=True, help="output .onnx path (.safetensors with --weights-only)")
    p.add_argument(
        "--weights-only",
        action="store_true",
        help="write the weights and config as a safetensors file instead of ONNX (loadable "
        "without pickles; --checkpoint and training's --init-from/--teacher accept it)",
    )
    p.add_argument("--width", type=int, default=None, help="network input width (default: the config's)")
    p.add_argument("--height", type=int, default=None, help="network input height (default: the config's)")
    p.add_argument("--compress", choices=["none", "int8"], default="none", help="int8 conv weights (~4x smaller)")
    p.add_argument(
        "--quantize",
        choices=["none", "int8"],
        default="none",
        help="deprecated: run `python -m planedepth_train.quantize --model OUT` on the export "
        "instead (int8 static QDQ calibrated on synthetic frames)",
    )
    p.add_argument("--world", default="", help="with the deprecated --quantize: synthetic world (default: generate)")
    p.add_argument("--calib-frames", type=int, default=16, help="with the deprecated --quantize: calibration frames")
    p.add_argument("--test-frames", type=int, default=8, help="with the deprecated --quantize: accuracy frames")
    p.add_argument(
        "--tol",
        type=float,
        default=DEFAULT_TOL,
        help=f"max |onnxruntime - torch| allowed, relative to max(1, max|torch|) of each output "
        f"(default {DEFAULT_TOL:g}: about 4x the fp32 noise of the official HR network)",
    )
    p.add_argument("--compress-tol", type=float, default=0.1, help="the same for the int8-compressed graph")
    return p.parse_args(argv)


#: Printed when the deprecated `export --quantize int8` is used.
QUANTIZE_DEPRECATED = (
    "warning: `export --quantize int8` is deprecated; export the float model, then run "
    "`python -m planedepth_train.quantize --model MODEL.onnx --out MODEL-int8.onnx`"
)


def write_weights(args: argparse.Namespace, model: nn.Module, cfg: Config, meta: dict[str, Any], source: str) -> int:
    """`--weights-only`: the safetensors weights file instead of ONNX."""
    path = save_weights(args.out, model, cfg, meta.get("stage"), meta.get("step"))
    size = path.stat().st_size / 1e6
    print(f"wrote {path} ({size:.1f} MB safetensors, {cfg.name}, {cfg.n_planes} planes, {source})")
    return 0


def build_graph(
    model: nn.Module,
    tmpdir: Path,
    args: argparse.Namespace,
    cfg: Config,
    meta: dict[str, Any],
    source: str,
    size: tuple[int, int],
) -> Path:
    """The verified ONNX file in `tmpdir`: the exported graph, its weights int8-compressed with
    `--compress int8`, and the `planedepth.*` metadata."""
    width, height = size
    compress = args.compress == "int8"
    raw = tmpdir / "raw.onnx"
    export_onnx(model, raw, width, height)
    if compress:  # the fp32 graph before its weights are compressed
        verify(model, raw, width, height, args.tol)
    proto = onnx.load(str(raw), load_external_data=True)
    if compress:
        n = compress_onnx_int8(proto)
        print(f"compress: {n} convolution weights stored as int8 (verified below with --compress-tol)")
    del proto.metadata_props[:]
    props = metadata(cfg, width, height, meta.get("stage"), meta.get("step"), source, meta.get("extra"))
    props["planedepth.variant"] = "fp32-int8-weights" if compress else "fp32"
    props["planedepth.training_data"] = training_data(args, meta)
    for k, v in props.items():
        proto.metadata_props.append(onnx.StringStringEntryProto(key=k, value=v))
    onnx.checker.check_model(proto)
    final = tmpdir / "final.onnx"
    onnx.save(proto, str(final))
    verify(model, final, width, height, args.compress_tol if compress else args.tol)
    return final


def quantize_deprecated(final: Path, out: Path, args: argparse.Namespace) -> None:
    """The old `--quantize int8`: the quantize entry point's step on the export, with a warning."""
    from .quantize import QuantizeConfig, print_report, quantize_model

    print(QUANTIZE_DEPRECATED, file=sys.stderr)
    qc = QuantizeConfig(calib_frames=args.calib_frames, test_frames=args.test_frames, world=args.world)
    print_report(quantize_model(final, out, qc))


def write_onnx(args: argparse.Namespace, model: nn.Module, cfg: Config, meta: dict[str, Any], source: str) -> int:
    """The ONNX export to `--out` (atomically: built and verified in a temporary folder beside it)."""
    width = args.width or cfg.width
    height = args.height or cfg.height
    if width % 32 or height % 32:
        print(f"error: --width/--height must be multiples of 32, got {width}x{height}", file=sys.stderr)
        return 2
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=out.parent, prefix=f".{out.name}.") as tmpdir:
        final = build_graph(model, Path(tmpdir), args, cfg, meta, source, (width, height))
        if args.quantize == "int8":
            quantize_deprecated(final, out, args)
        else:
            os.replace(final, out)
    if args.save_checkpoint:
        ckpt = save_checkpoint(
            args.save_checkpoint, model, cfg, stage=cfg.stage, step=0, extra={"source": source, **meta.get("extra", {})}
        )
        print(f"wrote {ckpt} (planedepth_train checkpoint: --init-from / stage-3 --teacher)")
    size = out.stat().st_size / 1e6
    print(f"wrote {out} ({size:.1f} MB, {cfg.name} {width}x{height}, {cfg.n_planes} planes, {source})")
    return 0


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    if args.save_checkpoint and not args.official_weights:
        print("error: --save-checkpoint needs --official-weights", file=sys.stderr)
        return 2
    try:
        model, cfg, meta, source = load(args)
    except ValueError as e:  # OfficialImportError, ConfigError: the message names file and problem
        print(f"error: {e}", file=sys.stderr)
        return 2
    if args.weights_only:
        return write_weights(args, model, cfg, meta, source)
    try:
        return write_onnx(args, model, cfg, meta, source)
    except VerifyError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    raise SystemExit(main())
