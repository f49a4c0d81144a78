"""Issue 29, the training side: no code runs from a checkpoint or a pickled weights file, the
thread count of a run survives `--resume`, and bad files give a one-line message naming the
file and the key (no traceback)."""

from __future__ import annotations

import builtins
import json
import pickletools
import random
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
import torch
from safetensors.torch import save_file

from planedepth_train import export, trainer
from planedepth_train.checkpoint import (
    CONFIG_KEY,
    FORMAT,
    FORMAT_KEY,
    UnsafeFileError,
    load_checkpoint,
    model_from_checkpoint,
    rng_state,
    save_checkpoint,
    set_rng_state,
)
from planedepth_train.config import Config, ConfigError
from planedepth_train.losses import VGGPerceptual
from planedepth_train.models import build_model
from planedepth_train.models.encoder import load_torchvision_weights
from planedepth_train.train import main as train_main
from tests.reference.toy_stereo import write_toy_stereo

torch.set_num_threads(1)


class Evil:
    """Unpickling this creates `marker` (what a crafted file could do instead: anything)."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):  # type: ignore[no-untyped-def]
        return (builtins.exec, (f"open({str(self.marker)!r}, 'w').close()",))


def crafted(path: Path, marker: Path, legacy: bool = False) -> Path:
    """A `.ckpt` with the keys of a checkpoint whose model entry runs code when unpickled."""
    payload = {"model": {"w": Evil(marker)}, "config": {}}
    torch.save(payload, path, _use_new_zipfile_serialization=not legacy)
    return path


def pickle_calls(path: Path, func: str, text: str) -> bool:
    """Whether the zip checkpoint's pickle imports `builtins.<func>`, calls it (REDUCE) and
    carries `text` among its strings, read with pickletools: nothing of it runs."""
    with zipfile.ZipFile(path) as z:
        data = z.read(next(n for n in z.namelist() if n.endswith("data.pkl")))
    ops = [(op.name, arg) for op, arg, _ in pickletools.genops(data)]
    strings = [a for _, a in ops if isinstance(a, str)]
    imports = [a.split()[-1] for n, a in ops if n == "GLOBAL"]  # "module name"
    return "REDUCE" in {n for n, _ in ops} and func in imports and any(text in s for s in strings)


def tiny_cfg() -> Config:
    cfg = Config.preset("tiny")
    cfg.pretrained = ""
    return cfg


@pytest.mark.parametrize("legacy", [False, True])
def test_a_crafted_checkpoint_is_refused_and_runs_nothing(tmp_path: Path, capsys, legacy: bool) -> None:
    marker = tmp_path / "marker"
    evil = crafted(tmp_path / "evil.ckpt", marker, legacy)
    with pytest.raises(UnsafeFileError, match="evil.ckpt: refused"):
        load_checkpoint(evil)
    # export --checkpoint: a one-line error naming the file
    assert export.main(["--checkpoint", str(evil), "--out", str(tmp_path / "m.onnx")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: checkpoint ") and "evil.ckpt" in err and "refused" in err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    # train --init-from / --teacher / --resume go through the same loader
    base = ["--data-root", str(tmp_path / "nodata"), "--train-split", str(tmp_path / "nosplit")]
    run = tmp_path / "run"
    run.mkdir()
    crafted(run / "last.ckpt", marker, legacy)
    assert train_main([*base, "--out", str(run), "--resume"]) == 2
    assert "last.ckpt: refused" in capsys.readouterr().err
    with pytest.raises(UnsafeFileError):
        model_from_checkpoint(evil)  # the --teacher path
    official = tmp_path / "official" / "w"
    official.mkdir(parents=True)
    crafted(official / "encoder.pth", marker, legacy)
    crafted(official / "depth.pth", marker, legacy)
    assert export.main(["--official-weights", str(official), "--out", str(tmp_path / "m.onnx")]) == 2
    err = capsys.readouterr().err
    assert "encoder.pth: refused" in err and len(err.strip().splitlines()) == 1
    assert not marker.exists()
    if not legacy:  # the file is a real attack: its pickle calls exec on the marker's code
        assert pickle_calls(evil, "exec", str(marker))


def test_pickled_pretrained_and_vgg_weights_are_refused_with_a_message(tmp_path: Path) -> None:
    marker = tmp_path / "marker"
    evil = tmp_path / "resnet.pth"
    torch.save({"conv1.weight": Evil(marker)}, evil)
    net = build_model(tiny_cfg()).encoder.encoder
    with pytest.raises(ValueError, match="pretrained weights .*resnet.pth: refused"):
        load_torchvision_weights(net, evil)
    with pytest.raises(ValueError, match="VGG19 weights .*resnet.pth: refused"):
        VGGPerceptual(evil)
    garbage = tmp_path / "garbage.pth"
    garbage.write_bytes(b"PK\x03\x04 a truncated zip, not a torch file")
    with pytest.raises(ValueError, match="garbage.pth: cannot be read"):
        load_torchvision_weights(net, garbage)
    assert not marker.exists()


def test_own_checkpoints_of_both_layouts_load_and_restore_the_rngs(tmp_path: Path) -> None:
    model, cfg = build_model(tiny_cfg()), tiny_cfg()
    random.seed(3)
    np.random.seed(3)
    torch.manual_seed(3)
    new = rng_state()
    assert isinstance(new["numpy"][1], torch.Tensor)  # stored as a tensor, not a numpy array
    old = {"python": random.getstate(), "numpy": np.random.get_state(), "torch": torch.get_rng_state()}
    want = (random.random(), np.random.rand(), float(torch.rand(1)))
    for name, rng in (("new", [new]), ("old", old)):
        path = save_checkpoint(tmp_path / f"{name}.ckpt", model, cfg, step=4, rng=rng)
        state = load_checkpoint(path)
        assert state["step"] == 4
        assert all(torch.equal(state["model"][k], v) for k, v in model.state_dict().items())
        saved = state["rng"]
        random.seed(0)
        np.random.seed(0)
        set_rng_state(saved[0] if isinstance(saved, list) else saved)
        assert (random.random(), np.random.rand(), float(torch.rand(1))) == want, name


def _toy(tmp_path: Path) -> list[str]:
    split = write_toy_stereo(tmp_path / "data", n_frames=2, height=48, width=120, disparity=3)
    return [
        "--config",
        "tiny",
        "--data-root",
        str(tmp_path / "data"),
        "--train-split",
        str(split),
        "--out",
        str(tmp_path / "run"),
    ]


def test_resume_reuses_the_recorded_thread_count(tmp_path: Path, monkeypatch, capsys) -> None:
    args = _toy(tmp_path)
    small = ["width=128", "height=64", "batch_size=2", "n_vertical=9", "n_ground=4", "log_every=1"]
    try:
        monkeypatch.setattr(trainer, "auto_threads", lambda load=None: 2)
        assert train_main([*args, "--steps", "1", *small]) == 0  # threads=0: the auto rule
        assert load_checkpoint(tmp_path / "run" / "last.ckpt")["threads"] == 2
        monkeypatch.setattr(trainer, "auto_threads", lambda load=None: 1)  # a loaded machine now
        assert train_main([*args, "--steps", "2", "--resume"]) == 0
        assert torch.get_num_threads() == 2
        assert load_checkpoint(tmp_path / "run" / "last.ckpt")["threads"] == 2
        capsys.readouterr()
        assert train_main([*args, "--steps", "3", "--resume", "threads=1"]) == 0
        err = capsys.readouterr().err
        assert "threads=1 overrides the 2 thread(s) recorded" in err
        assert load_checkpoint(tmp_path / "run" / "last.ckpt")["threads"] == 1
    finally:
        torch.set_num_threads(1)


def weights_file(path: Path, config: str) -> Path:
    model = build_model(tiny_cfg())
    tensors = {k: v.contiguous() for k, v in model.state_dict().items()}
    save_file(tensors, str(path), metadata={FORMAT_KEY: FORMAT, CONFIG_KEY: config})
    return path


@pytest.mark.parametrize(
    ("config", "pattern"),
    [
        (None, r"metadata key planedepth.config: .*width/height must be <= 8192"),
        ("{not json", r"metadata key planedepth.config is not JSON"),
        ("[" * 100000, r"metadata key planedepth.config is (nested too deeply|not JSON)"),
        ('{"width": "wide"}', r"config key 'width' must be an integer, got 'wide'"),
        ('{"d_min": NaN}', r"config key 'd_min' must be a finite number"),
        ('{"d_min": 400.0}', r"0 < d_min < d_max, got .*d_min=400.0, d_max=300.0"),
    ],
)
def test_a_bad_weights_file_config_is_one_line_naming_file_and_key(
    tmp_path: Path, capsys, config: str | None, pattern: str
) -> None:
    if config is None:  # 10^9 x 10^9: refused before anything is allocated
        config = json.dumps({**tiny_cfg().to_dict(), "width": 10**9, "height": 10**9})
    path = weights_file(tmp_path / "w.safetensors", config)
    assert export.main(["--checkpoint", str(path), "--out", str(tmp_path / "m.onnx")]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: weights file {path}"), err
    assert len(err.strip().splitlines()) == 1
    import re

    assert re.search(pattern, err), err


def test_batch_size_messages_say_the_rule_that_failed() -> None:
    with pytest.raises(ConfigError, match=r"batch_size must be even with flip_right=true.*got 1") as e:
        Config.preset("tiny").override(["batch_size=1"]).validate()
    assert ">= 1" not in str(e.value)
    Config.preset("tiny").override(["batch_size=1", "flip_right=false"]).validate()
    with pytest.raises(ConfigError, match=r"batch_size must be >= 1, got 0"):
        Config.preset("tiny").override(["batch_size=0"]).validate()


def test_the_cli_prints_an_error_line_not_a_traceback(tmp_path: Path) -> None:
    path = weights_file(tmp_path / "w.safetensors", "{not json")
    cmd = [sys.executable, "-m", "planedepth_train.export", "--checkpoint", str(path), "--out", str(tmp_path / "m")]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert res.returncode != 0 and "Traceback" not in res.stderr
    assert res.stderr.startswith("error: ") and "w.safetensors" in res.stderr
