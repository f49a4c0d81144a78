"""Import the released PlaneDepth checkpoints (svip-lab/PlaneDepth, `--net_type ResNet`).

A released model is a folder with ``encoder.pth`` (the ``ResnetEncoder`` state_dict plus the integer
keys ``height`` and ``width``, as the official ``Trainer.save_model`` writes it) and ``depth.pth``
(the ``DepthDecoder`` state_dict), optionally with the run's ``opt.json`` one level up. The import
is a renaming onto this project's ``PlaneDepthNet`` (the networks are the same function, see
docs/official-models.md): the architecture is read from the keys, ``opt.json`` (or the official
defaults) gives the plane set, and what this project cannot reproduce is refused by name.

The official decoder keeps its modules in an ``OrderedDict`` turned into ``nn.ModuleList``
``decoder``; its indices follow the construction order and shift when a block is absent::

    [epconv if num_ep > 0] + upconv (4,0), (4,1), ..., (0,1) + [denseaspp] + dispconv
    + [sigmaconv if use_mixture_loss] + [residualconv if plane_residual]
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from .config import KITTI_BASELINE_M, MAX_SIDE, Config, ConfigError

#: Official ``DepthDecoder`` constants: ground heights in net units (x 5.4 = metres).
OFFICIAL_XZ_MIN = 0.1852
OFFICIAL_XZ_MAX = 0.3704
STEREO_SCALE_FACTOR = 5.4
#: ``options.py`` defaults used when no ``opt.json`` is found.
OFFICIAL_DEFAULTS: dict[str, Any] = {
    "disp_levels": 49,
    "xz_levels": 14,
    "yz_levels": 0,
    "disp_min": 2.0,
    "disp_max": 300.0,
    "num_ep": 8,
    "pe_type": "neural",
    "render_probability": False,
}
#: ``opt.json`` keys the import reads (the flags below are otherwise inferred from the keys).
OPT_KEYS = tuple(OFFICIAL_DEFAULTS) + ("use_denseaspp", "plane_residual", "use_mixture_loss", "net_type")
#: ResNet block counts of layer1..layer4 (torchvision).
RESNET_BLOCKS = {
    (2, 2, 2, 2, False): 18,
    (3, 4, 6, 3, False): 34,
    (3, 4, 6, 3, True): 50,
    (3, 4, 23, 3, True): 101,
    (3, 8, 36, 3, True): 152,
}
_ASPP_OFFICIAL = ("ASPP_3", "ASPP_6", "ASPP_12", "ASPP_18", "ASPP_24")


class OfficialImportError(ValueError):
    """An official checkpoint folder that cannot be imported; the message names file and reason."""


@dataclass
class OfficialImport:
    """The imported network's config, its state_dict in this project's keys, and provenance."""

    cfg: Config
    state: dict[str, torch.Tensor]
    origin: dict[str, str]  # project key -> official key
    folder: Path
    opt_json: Path | None
    encoder_layers: int


def _load(path: Path) -> dict[str, Any]:
    if not path.is_file():
        raise OfficialImportError(f"{path}: not found (an official weights folder holds encoder.pth and depth.pth)")
    from .checkpoint import safe_torch_load

    try:  # weights_only=True; a crafted or legacy pickle is refused in one line naming the file
        obj = safe_torch_load(path, "official weights")
    except ValueError as e:
        raise OfficialImportError(str(e)) from None
    if not isinstance(obj, dict):
        raise OfficialImportError(f"{path}: not a state_dict (a {type(obj).__name__})")
    return obj


def read_options(folder: Path) -> tuple[dict[str, Any], Path | None]:
    """The ``OPT_KEYS`` found in ``folder/../opt.json`` (empty, None without the file)."""
    path = folder.resolve().parent / "opt.json"
    if not path.is_file():
        return {}, None
    try:
        saved = json.loads(path.read_bytes().decode("utf-8"))
    except UnicodeDecodeError as e:
        raise OfficialImportError(f"{path}: not UTF-8 text ({e.reason} at byte {e.start})") from None
    except RecursionError:
        raise OfficialImportError(f"{path}: JSON nested too deeply to be an options file") from None
    except (OSError, json.JSONDecodeError) as e:
        raise OfficialImportError(f"{path}: not readable JSON ({e})") from e
    if not isinstance(saved, dict):
        raise OfficialImportError(f"{path}: expected a JSON object of training options")
    opts = {k: saved[k] for k in OPT_KEYS if k in saved}
    check_option_types(opts, path)
    return opts, path


#: The JSON type of each ``opt.json`` key the import reads.
OPT_TYPES: dict[str, type] = {
    **{k: type(v) for k, v in OFFICIAL_DEFAULTS.items()},
    "use_denseaspp": bool,
    "plane_residual": bool,
    "use_mixture_loss": bool,
    "net_type": str,
}


def check_option_types(opts: dict[str, Any], path: Path) -> None:
    """Each option of the expected JSON type (a float key takes an integer too), finite, and
    ``disp_min < disp_max``; OfficialImportError naming the file and the key otherwise."""
    for k, v in opts.items():
        want = OPT_TYPES[k]
        ok = isinstance(v, want) and not (want is int and isinstance(v, bool))
        if want is float:
            ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
        if not ok:
            kind = "a finite number" if want is float else {int: "an integer", bool: "true/false"}.get(want, "a string")
            raise OfficialImportError(f"{path}: key {k!r} must be {kind}, got {v!r:.60}")
    lo = opts.get("disp_min", OFFICIAL_DEFAULTS["disp_min"])
    hi = opts.get("disp_max", OFFICIAL_DEFAULTS["disp_max"])
    if not 0 < lo < hi:
        raise OfficialImportError(
            f"{path}: keys 'disp_min' and 'disp_max' need 0 < disp_min < disp_max, got {lo}, {hi}"
        )


def _refuse(what: str, option: str, why: str) -> OfficialImportError:
    return OfficialImportError(f"{what}: {option} is not supported by this project ({why})")


def encoder_layers(keys: set[str], where: str) -> int:
    """ResNet depth from the block counts of layer1..4 and the bottleneck (``conv3``) keys."""
    counts = []
    for layer in range(1, 5):
        blocks = {int(m.group(1)) for k in keys if (m := re.match(rf"encoder\.layer{layer}\.(\d+)\.", k))}
        counts.append(max(blocks) + 1 if blocks else 0)
    bottleneck = any(re.match(r"encoder\.layer1\.0\.conv3\.", k) for k in keys)
    layers = RESNET_BLOCKS.get((counts[0], counts[1], counts[2], counts[3], bottleneck))
    if layers is None:
        raise OfficialImportError(
            f"{where}: not a torchvision ResNet encoder (blocks per layer {counts}, bottleneck {bottleneck})"
        )
    return layers


def _kind(sub: set[str], shapes: dict[str, torch.Size]) -> str:
    """What an official decoder module is, from its key suffixes."""
    if any(k.startswith("ASPP_3.") for k in sub):
        return "denseaspp"
    if "conv.conv.weight" in sub:
        return "convblock"
    if "conv.weight" in sub:
        return "conv3x3"
    if {"0.weight", "2.weight"} <= sub:
        return "epconv" if shapes["0.weight"][1] == 2 else "residualconv"
    return "unknown"


def decoder_layout(dec: dict[str, torch.Tensor], where: str) -> list[str]:
    """The role of each ``decoder.{i}`` module, checked against the official construction order."""
    groups: dict[int, dict[str, torch.Size]] = {}
    for k, v in dec.items():
        m = re.match(r"decoder\.(\d+)\.(.+)$", k)
        if m is None:
            raise OfficialImportError(
                f"{where}: key {k!r} is not an official DepthDecoder key "
                "(FalNet / PladeNet checkpoints are not supported)"
            )
        groups.setdefault(int(m.group(1)), {})[m.group(2)] = v.shape
    if groups and sorted(groups) == list(range(1, len(groups) + 1)):  # a parameter-free module 0
        raise _refuse(where, "pe_type=frequency (decoder module 0 has no weights)", "frequency positional encoding")
    if sorted(groups) != list(range(len(groups))):
        raise OfficialImportError(f"{where}: decoder indices {sorted(groups)} are not 0..{len(groups) - 1}")
    kinds = [_kind(set(groups[i]), groups[i]) for i in range(len(groups))]
    roles: list[str] = []
    rest = list(kinds)
    if rest[:1] == ["epconv"]:
        roles.append(rest.pop(0))
    if rest[:10] != ["convblock"] * 10:
        raise OfficialImportError(f"{where}: expected 10 upconv blocks after the NPE, found modules {kinds}")
    roles += [f"upconv{j % 2}.{j // 2}" for j in range(10)]
    rest = rest[10:]
    if rest[:1] == ["denseaspp"]:
        roles.append(rest.pop(0))
    heads = ["dispconv", "sigmaconv"]
    while rest[:1] == ["conv3x3"] and heads:
        roles.append(heads.pop(0))
        rest.pop(0)
    if rest[:1] == ["residualconv"]:
        roles.append(rest.pop(0))
    if rest or "dispconv" not in roles:
        raise OfficialImportError(
            f"{where}: decoder modules {kinds} do not follow the official order "
            "[epconv] upconv x10 [denseaspp] dispconv [sigmaconv] [residualconv]"
        )
    return roles


def _aspp_key(rest: str) -> str:
    block, layer, param = rest.split(".", 2)
    if block == "classification" and layer == "1":
        return f"project.1.{param}"
    if block not in _ASPP_OFFICIAL:
        raise KeyError(rest)
    i = _ASPP_OFFICIAL.index(block)
    names = ("conv1", "norm2", "conv2") if i == 0 else ("norm1", "conv1", "norm2", "conv2")
    index = (1, 2, 4) if i == 0 else (0, 2, 3, 5)
    return f"blocks.{i}.{index[names.index(layer)]}.{param}"


def project_key(role: str, rest: str) -> str:
    """This project's key of official ``decoder.{i}.{rest}`` for module role `role`."""
    if role == "epconv":
        return f"npe.net.{rest}"
    if role.startswith("upconv"):
        return f"decoder.{role}.{rest}"
    if role == "denseaspp":
        return f"decoder.aspp.{_aspp_key(rest)}"
    return f"heads.{role}.{rest}"


def map_state(
    enc: dict[str, Any], dec: dict[str, Any], enc_path: Path, dec_path: Path
) -> tuple[dict[str, torch.Tensor], dict[str, str], list[str]]:
    """(project state_dict, project key -> official key, decoder roles); unmapped keys raise."""
    state: dict[str, torch.Tensor] = {}
    origin: dict[str, str] = {}
    bad: list[str] = []
    for k, v in enc.items():
        if k in ("height", "width") or k.startswith("encoder.fc."):
            continue
        if k.startswith("encoder.") and isinstance(v, torch.Tensor):
            state[f"encoder.{k}"] = v
            origin[f"encoder.{k}"] = f"encoder.pth:{k}"
        else:
            bad.append(k)
    if bad:
        raise OfficialImportError(f"{enc_path}: keys that are not ResnetEncoder weights: {sorted(bad)}")
    tensors = {k: v for k, v in dec.items() if isinstance(v, torch.Tensor)}
    if len(tensors) != len(dec):
        raise OfficialImportError(f"{dec_path}: non-tensor entries {sorted(set(dec) - set(tensors))}")
    roles = decoder_layout(tensors, str(dec_path))
    for k, v in tensors.items():
        _, i, rest = k.split(".", 2)
        try:
            ours = project_key(roles[int(i)], rest)
        except (KeyError, ValueError):
            bad.append(k)
            continue
        state[ours] = v
        origin[ours] = f"depth.pth:{k}"
    if bad:
        raise OfficialImportError(f"{dec_path}: keys with no counterpart in this project's network: {sorted(bad)}")
    return state, origin, roles


def check_supported(opts: dict[str, Any], where: str) -> None:
    """Refuse the official options this project cannot reproduce, naming the option."""
    if opts.get("net_type", "ResNet") != "ResNet":
        raise _refuse(where, f"net_type={opts['net_type']}", "only the ResNet DepthDecoder network is")
    if int(opts["yz_levels"]) > 0:
        raise _refuse(where, f"yz_levels={opts['yz_levels']}", "side-wall planes")
    if opts["render_probability"]:
        raise _refuse(where, "render_probability", "NeRF-style alpha compositing")
    if opts["pe_type"] != "neural":
        raise _refuse(where, f"pe_type={opts['pe_type']}", "frequency positional encoding")


def plane_counts(opts: dict[str, Any], idx: dict[str, int], dec: dict[str, Any], where: str) -> tuple[int, int]:
    """(vertical, ground) planes of the options, checked against the heads' output channels."""
    if "sigmaconv" not in idx:
        raise _refuse(
            where,
            "use_mixture_loss=false (depth.pth has no sigmaconv)",
            "the official composition needs the Laplace scales",
        )
    n_planes = int(dec[f"decoder.{idx['dispconv']}.conv.weight"].shape[0])
    n_sigma = int(dec[f"decoder.{idx['sigmaconv']}.conv.weight"].shape[0])
    if n_planes == n_sigma - 1:
        raise _refuse(
            where, "render_probability (dispconv has one plane less than sigmaconv)", "NeRF-style alpha compositing"
        )
    n_vertical, n_ground = int(opts["disp_levels"]), int(opts["xz_levels"])
    if n_planes != n_vertical + n_ground or n_sigma != n_planes:
        raise OfficialImportError(
            f"{where}: dispconv has {n_planes} output planes, sigmaconv {n_sigma}; the "
            f"options give disp_levels + xz_levels = {n_vertical} + {n_ground}"
        )
    return n_vertical, n_ground


def network_flags(
    saved: dict[str, Any], idx: dict[str, int], dec: dict[str, Any], layers: int, where: str
) -> dict[str, Any]:
    """The network switches the weights imply (DenseASPP, residuals, NPE channels), checked
    against the options that opt.json states."""
    num_ep = int(dec[f"decoder.{idx['epconv']}.2.weight"].shape[0]) if "epconv" in idx else 0
    in_bottleneck = int(dec[f"decoder.{idx['upconv0.0']}.conv.conv.weight"].shape[1])
    if not num_ep and in_bottleneck != (2048 if layers >= 50 else 512):
        raise _refuse(
            where,
            "pe_type=frequency (upconv(4,0) takes extra channels, no epconv weights)",
            "frequency positional encoding",
        )
    flags = {
        "use_denseaspp": "denseaspp" in idx,
        "plane_residual": "residualconv" in idx,
        "use_mixture_loss": True,
        "num_ep": num_ep,
    }
    clash = [f"{k}={saved[k]} (weights: {v})" for k, v in flags.items() if k in saved and saved[k] != v]
    if clash:
        raise OfficialImportError(f"{where}: the options disagree with the weights: {clash}")
    return flags


def config_for(
    saved: dict[str, Any], roles: list[str], dec: dict[str, Any], layers: int, width: int, height: int, where: str
) -> Config:
    """This project's config of the imported network (`saved`: the opt.json options, over the
    official defaults); refuses what it cannot reproduce, naming the option."""
    opts = {**OFFICIAL_DEFAULTS, **saved}
    check_supported(opts, where)
    idx = {r: i for i, r in enumerate(roles)}
    n_vertical, n_ground = plane_counts(opts, idx, dec, where)
    flags = network_flags(saved, idx, dec, layers, where)
    num_ep = flags["num_ep"]
    cfg = Config.preset("paper").override(
        [
            f"encoder_layers={layers}",
            f"use_denseaspp={flags['use_denseaspp']}",
            f"use_npe={num_ep > 0}",
            f"num_ep={num_ep or OFFICIAL_DEFAULTS['num_ep']}",
            f"plane_residual={flags['plane_residual']}",
            f"n_vertical={n_vertical}",
            f"n_ground={n_ground}",
            f"d_min={float(opts['disp_min'])}",
            f"d_max={float(opts['disp_max'])}",
            f"h_min={OFFICIAL_XZ_MIN * STEREO_SCALE_FACTOR}",
            f"h_max={OFFICIAL_XZ_MAX * STEREO_SCALE_FACTOR}",
            f"baseline={KITTI_BASELINE_M}",
            f"width={width}",
            f"height={height}",
            f"stage={1 if width <= 640 else 2}",
            f"do_crop={width <= 640}",
        ]
    )
    cfg.pretrained = ""
    cfg.name = f"official-resnet{layers}"
    try:
        return cfg.validate()
    except ConfigError as e:
        raise OfficialImportError(f"{where}: the imported options give an invalid config: {e}") from None


def import_official(folder: str | Path) -> OfficialImport:
    """Read an official weights folder into this project's config and state_dict keys."""
    folder = Path(folder)
    if not folder.is_dir():
        raise OfficialImportError(f"{folder}: not a directory (expected an official weights folder)")
    for other in ("plade.pth", "fal.pth"):
        if (folder / other).is_file() and not (folder / "depth.pth").is_file():
            raise _refuse(str(folder / other), "PladeNet / FalNet", "only the ResNet DepthDecoder network is")
    enc_path, dec_path = folder / "encoder.pth", folder / "depth.pth"
    enc, dec = _load(enc_path), _load(dec_path)
    sizes = {k: enc.get(k) for k in ("height", "width")}
    width, height = sizes["width"], sizes["height"]
    if not (isinstance(width, int) and width > 0 and isinstance(height, int) and height > 0):
        raise OfficialImportError(
            f"{enc_path}: needs integer 'height' and 'width' entries (official save_model), found {sizes}"
        )
    if max(width, height) > MAX_SIDE:
        raise OfficialImportError(
            f"{enc_path}: entries 'height' and 'width' ({height}x{width}) exceed the largest "
            f"supported input side, {MAX_SIDE}"
        )
    saved, opt_path = read_options(folder)
    state, origin, roles = map_state(enc, dec, enc_path, dec_path)
    layers = encoder_layers(set(enc), str(enc_path))
    where = str(opt_path) if opt_path else str(dec_path)
    cfg = config_for(saved, roles, dec, layers, width, height, where)
    return OfficialImport(cfg=cfg, state=state, origin=origin, folder=folder, opt_json=opt_path, encoder_layers=layers)


def official_model(folder: str | Path) -> tuple[torch.nn.Module, OfficialImport]:
    """The imported network (eval mode); missing or unexpected keys raise with their list."""
    from .models import build_model

    imp = import_official(folder)
    model = build_model(imp.cfg)
    want = model.state_dict()
    missing = sorted(set(want) - set(imp.state))
    unexpected = sorted(imp.origin[k] for k in set(imp.state) - set(want))
    shapes = sorted(
        f"{imp.origin[k]} {tuple(imp.state[k].shape)} (needs {tuple(want[k].shape)})"
        for k in set(want) & set(imp.state)
        if want[k].shape != imp.state[k].shape
    )
    if missing or unexpected or shapes:
        raise OfficialImportError(
            f"{imp.folder}: the weights do not fit the inferred {imp.cfg.encoder_layers}-layer "
            f"network: missing {missing}, unmapped {unexpected}, wrong shape {shapes}"
        )
    model.load_state_dict({k: v.float() if v.is_floating_point() else v for k, v in imp.state.items()})
    return model.eval(), imp
