"""Checkpoints and weights files, written atomically (a temporary file, then a rename).

- A checkpoint (`.ckpt`) is one torch.save dict: model, config, step, epoch, optimiser,
  scheduler and RNG states (`save_checkpoint`, `load_checkpoint`).
- A weights file (`.safetensors`) holds the network's tensors plus its config as metadata,
  loadable without unpickling anything (`save_weights`, `load_weights`).

`model_from_checkpoint` and `read_training_state` accept either kind (`is_weights_file`).

Nothing in a file runs code: checkpoints are read with ``torch.load(weights_only=True)``; the
RNG states are stored as tensors and plain types (`rng_state`), and the numpy arrays of
checkpoints written before that are the only other types allowed (`SAFE_NUMPY`). A file that
needs anything more (a crafted pickle), or a legacy non-zip torch file, is refused with a
message naming it (`UnsafeFileError`, a ValueError)."""

from __future__ import annotations

import json
import os
import pickle
import random
import re
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch
from safetensors import SafetensorError, safe_open
from safetensors.torch import save_file
from torch import nn

from .config import Config
from .models import build_model

#: Bumped when the checkpoint layout changes.
CHECKPOINT_VERSION = 1

#: Metadata keys of a weights file (safetensors metadata values are strings).
CONFIG_KEY = "planedepth.config"
STAGE_KEY = "planedepth.stage"
STEP_KEY = "planedepth.step"
FORMAT_KEY = "planedepth.format"
FORMAT = "planedepth-weights-1"


class UnsafeFileError(ValueError):
    """A torch file that cannot be read without running code from it (refused)."""


def _numpy_globals() -> list[Any]:
    """The numpy types of an RNG state saved by an older version (uint32 array of MT19937)."""
    core = getattr(np, "_core", None) or np.core
    return [core.multiarray._reconstruct, np.ndarray, np.dtype, type(np.dtype(np.uint32))]


#: Allowed beyond torch's weights-only set: numpy uint32 arrays (older checkpoints' RNG state).
SAFE_NUMPY = _numpy_globals()


def safe_torch_load(path: Path, what: str, map_location: str = "cpu", extra: list[Any] | None = None) -> Any:
    """``torch.load(weights_only=True)`` of `path`: tensors, containers and plain types only
    (plus `extra`). A file that would need more, or a legacy non-zip file (which torch cannot
    read without unpickling), raises UnsafeFileError naming `what` and the file."""
    try:
        with torch.serialization.safe_globals(extra or []):
            return torch.load(path, map_location=map_location, weights_only=True)
    except pickle.UnpicklingError as e:
        msg = str(e)
        if "not in the zipfile format" in msg:
            why = "a legacy (non-zip) torch file, which cannot be read without running code from it"
        else:
            m = re.search(r"(?:Unsupported global: GLOBAL|but got) ([^\s]+?)\.? ", msg)
            name = m.group(1).strip("<>'") if m else "a type outside tensors and plain data"
            why = f"it asks to run or build {name}, which a weights file never needs"
        raise UnsafeFileError(
            f"{what} {path}: refused ({why}); only safetensors files and this project's own "
            f"checkpoints are loaded (docs/training.md, 'What is safe to load')"
        ) from None
    except Exception as e:  # torch raises many types for corrupt files
        raise ValueError(f"{what} {path}: cannot be read ({e})") from e


def unwrap(model: nn.Module) -> nn.Module:
    """The bare module under DistributedDataParallel (or the model itself)."""
    inner = getattr(model, "module", None)
    return inner if isinstance(inner, nn.Module) else model


def rng_state() -> dict[str, Any]:
    """Python, numpy and torch (CPU and CUDA) generator states."""
    kind, keys, pos, has_gauss, gauss = np.random.get_state(legacy=True)
    keys = np.asarray(keys)
    state: dict[str, Any] = {
        "python": random.getstate(),
        # as a tensor and plain types, loadable with weights_only=True
        "numpy": (kind, torch.from_numpy(keys.astype(np.int64)), int(pos), int(has_gauss), float(gauss)),
        "torch": torch.get_rng_state(),
    }
    if torch.cuda.is_available():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def set_rng_state(state: dict[str, Any]) -> None:
    """Restore what `rng_state` captured."""
    py = state["python"]
    random.setstate((py[0], tuple(py[1]), py[2]))
    kind, keys, pos, has_gauss, gauss = state["numpy"]
    if isinstance(keys, torch.Tensor):
        keys = keys.numpy().astype(np.uint32)
    np.random.set_state((kind, keys, pos, has_gauss, gauss))
    torch.set_rng_state(state["torch"])
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


def file_mode() -> int:
    """The mode a plain new file gets under this process's umask (0644 under the usual 022);
    mkstemp's temporary files are 0600, so the checkpoint is set to this before the rename."""
    mask = os.umask(0o022)
    os.umask(mask)
    return 0o666 & ~mask


def save_checkpoint(
    path: str | os.PathLike[str],
    model: nn.Module,
    cfg: Config,
    *,
    stage: int | None = None,
    step: int = 0,
    epoch: int = 0,
    optimizer: torch.optim.Optimizer | None = None,
    scheduler: Any = None,
    rng: dict[str, Any] | list[dict[str, Any]] | None = None,
    extra: dict[str, Any] | None = None,
) -> Path:
    """Write the checkpoint dict to `path` atomically (a crash leaves the old file intact), with
    the mode of a plain new file (`file_mode`, 0644 under umask 022)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    state = {
        "model": {k: v.detach().cpu() for k, v in unwrap(model).state_dict().items()},
        "config": cfg.to_dict(),
        "stage": cfg.stage if stage is None else stage,
        "step": step,
        "epoch": epoch,
        "optimizer": optimizer.state_dict() if optimizer is not None else None,
        "scheduler": scheduler.state_dict() if scheduler is not None else None,
        "rng": rng if rng is not None else rng_state(),
        "version": CHECKPOINT_VERSION,
    }
    if extra:
        state.update(extra)

    def save(tmp: str) -> None:
        with open(tmp, "wb") as f:
            torch.save(state, f)
            f.flush()
            os.fsync(f.fileno())

    return write_atomic(path, save)


def write_atomic(path: Path, write: Callable[[str], None]) -> Path:
    """`write(tmp)` into a temporary file beside `path`, then give it a plain new file's mode
    (`file_mode`) and rename it over `path`: readers see the old file or the whole new one,
    never a part; on any error the temporary file is removed."""
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        write(tmp)
        os.chmod(tmp, file_mode())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def load_checkpoint(path: str | os.PathLike[str], map_location: str = "cpu") -> dict[str, Any]:
    """Read a checkpoint dict, with a clear error naming the file when it is not one."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint {path} not found")
    state = safe_torch_load(path, "checkpoint", map_location, SAFE_NUMPY)
    if not isinstance(state, dict) or "model" not in state or "config" not in state:
        raise ValueError(f"checkpoint {path}: not a planedepth_train checkpoint (no model/config)")
    return state


def save_weights(
    path: str | os.PathLike[str], model: nn.Module, cfg: Config, stage: Any = None, step: Any = None
) -> Path:
    """Write `model`'s state_dict and `cfg` to `path` (safetensors) atomically, mode 0644 under
    umask 022 (as checkpoints)."""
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
        raise ValueError(
            f"weights file {path}: no planedepth config in its metadata "
            f"(written by `python -m planedepth_train.export --weights-only`?)"
        )
    try:
        saved = json.loads(meta[CONFIG_KEY])
    except RecursionError:
        raise ValueError(f"weights file {path}: metadata key {CONFIG_KEY} is nested too deeply") from None
    except ValueError as e:
        raise ValueError(f"weights file {path}: metadata key {CONFIG_KEY} is not JSON ({e})") from None
    cfg = config_from(saved, f"weights file {path}: metadata key {CONFIG_KEY}")
    try:
        stage, step = int(meta.get(STAGE_KEY, cfg.stage)), int(meta.get(STEP_KEY, 0))
    except ValueError:
        raise ValueError(f"weights file {path}: metadata keys {STAGE_KEY}/{STEP_KEY} are not integers") from None
    info = {"stage": stage, "step": step, "epoch": None, "version": meta[FORMAT_KEY]}
    return state, cfg, info


def config_from(saved: Any, where: str) -> Config:
    """The validated Config of a saved dict; ValueError prefixed by `where` (file and key)."""
    if not isinstance(saved, dict):
        raise ValueError(f"{where}: not a JSON object of config keys")
    try:
        return Config.from_dict(saved).validate()
    except (ValueError, TypeError) as e:
        raise ValueError(f"{where}: {e}") from None


def is_weights_file(path: str | os.PathLike[str]) -> bool:
    """Whether `path` names a weights-only file (`.safetensors`) rather than a checkpoint."""
    return Path(path).suffix == ".safetensors"


def read_training_state(path: str | os.PathLike[str]) -> dict[str, Any]:
    """A checkpoint dict, or `{"model": state_dict}` for a weights file (no optimiser state)."""
    if is_weights_file(path):
        return {"model": load_weights(path)[0]}
    return load_checkpoint(path)


def model_from_checkpoint(path: str | os.PathLike[str]) -> tuple[nn.Module, Config, dict[str, Any]]:
    """`(model.eval(), cfg, meta)`; meta holds stage, step, epoch and version. A `.safetensors`
    path is read as a weights-only file (`load_weights`)."""
    if is_weights_file(path):
        weights, cfg, meta = load_weights(path)
    else:
        state = load_checkpoint(path)
        cfg = config_from(state["config"], f"checkpoint {path}: key 'config'")
        weights = state["model"]
        meta = {k: state.get(k) for k in ("stage", "step", "epoch", "version", "training_data")}
    cfg.pretrained = ""  # the weights come from the checkpoint
    model = build_model(cfg)
    model.load_state_dict(weights)
    return model.eval(), cfg, meta
