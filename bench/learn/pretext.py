"""Control 4's pretext: the encoder of a trained checkpoint as a torchvision ResNet state_dict.

The `init_sup` variant starts the method's encoder from the supervised ceiling's (`sup`), through
the same `pretrained=PATH` door an ImageNet ResNet would use (models/encoder.py); the decoder and
the plane heads start random. The pretext saw the world's dense ground truth: it is a control of
how much a better-initialised encoder closes the gap, not a self-supervised recipe.
"""

from __future__ import annotations

import os
from pathlib import Path

import torch

from planedepth_train.checkpoint import read_training_state

PREFIX = "encoder.encoder."


def encoder_state(ckpt: Path) -> dict[str, torch.Tensor]:
    """The ResNet weights of a checkpoint (or weights file), under torchvision's key names."""
    model = read_training_state(ckpt)["model"]
    state = {k[len(PREFIX) :]: v for k, v in model.items() if k.startswith(PREFIX)}
    if not state:
        raise SystemExit(f"error: {ckpt}: no encoder weights (no '{PREFIX}*' keys)")
    return state


def write_pretext(ckpt: Path, out: Path) -> Path:
    """Write the encoder of `ckpt` to `out` once (atomically); returns `out`."""
    if not ckpt.is_file():
        raise SystemExit(f"error: the pretext checkpoint {ckpt} does not exist (train the `sup` variant first)")
    if out.is_file() and out.stat().st_mtime >= ckpt.stat().st_mtime:
        return out
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".tmp")
    torch.save(encoder_state(ckpt), tmp)
    os.replace(tmp, out)
    return out
