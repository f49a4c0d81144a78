"""Weights-only files in the safetensors format: the network's tensors plus its config as
metadata, loadable without unpickling anything (`safetensors.torch.load_file`, or
`model_from_checkpoint`, which accepts a `.safetensors` path wherever a checkpoint goes)."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from torch import nn

from .config import Config

#: Metadata keys of a weights file (safetensors metadata values are strings).
CONFIG_KEY = "planedepth.config"
STAGE_KEY = "planedepth.stage"
STEP_KEY = "planedepth.step"
FORMAT_KEY = "planedepth.format"
FORMAT = "planedepth-weights-1"


def save_weights(path: str | os.PathLike[str], model: nn.Module, cfg: Config, stage: Any = None,
                 step: Any = None) -> Path:
    """Write `model`'s state_dict and `cfg` to `path` (safetensors) atomically, mode 0644 under
    umask 022 (as checkpoints)."""
    from safetensors.torch import save_file

    from .checkpoint import unwrap, write_atomic

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tensors = {k: v.detach().cpu().contiguous() for k, v in unwrap(model).state_dict().items()}
    meta = {
        FORMAT_KEY: FORMAT,
        CONFIG_KEY: json.dumps(cfg.to_dict(), sort_keys=True),
        STAGE_KEY: str(cfg.stage if stage is None else stage),
        STEP_KEY: str(0 if step is None else step),
    }
    return write_atomic(path, lambda tmp: save_file(tensors, tmp, metadata=meta))


def load_weights(path: str | os.PathLike[str]) -> tuple[dict[str, Any], Config, dict[str, Any]]:
    """(state_dict, cfg, meta) of a weights file; ValueError naming the file when it is not one."""
    from safetensors import SafetensorError, safe_open

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"weights file {path} not found")
    try:
        with safe_open(str(path), framework="pt") as f:
            meta = f.metadata() or {}
            state = {k: f.get_tensor(k) for k in f.keys()}
    except (SafetensorError, OSError) as e:
        raise ValueError(f"weights file {path}: not a safetensors file ({e})") from e
    if meta.get(FORMAT_KEY) != FORMAT or CONFIG_KEY not in meta:
        raise ValueError(f"weights file {path}: no planedepth config in its metadata "
                         f"(written by `python -m planedepth_train.export --weights-only`?)")
    cfg = Config.from_dict(json.loads(meta[CONFIG_KEY]))
    info = {"stage": int(meta.get(STAGE_KEY, cfg.stage)), "step": int(meta.get(STEP_KEY, 0)),
            "epoch": None, "version": meta[FORMAT_KEY]}
    return state, cfg, info
