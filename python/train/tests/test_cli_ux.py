"""The training side as a newcomer meets it: `--help` without torch, the run-directory guard,
checkpoint file modes, safetensors weights, export's output lines, and the curves picture."""

from __future__ import annotations

import os
import stat
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from planedepth_train import export, train
from planedepth_train.checkpoint import load_weights, model_from_checkpoint, save_checkpoint
from planedepth_train.config import Config
from planedepth_train.models import build_model
from planedepth_train.plots import MARKER_MAX_POINTS, curve_figure


def test_train_help_imports_no_torch_and_every_option_has_help() -> None:
    code = (
        "import sys, contextlib, io\n"
        "from planedepth_train import train\n"
        "buf = io.StringIO()\n"
        "with contextlib.redirect_stdout(buf), contextlib.suppress(SystemExit):\n"
        "    train.parse_args(['--help'])\n"
        "print('TORCH' if 'torch' in sys.modules else 'NO-TORCH')\n"
        "print(buf.getvalue())\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.startswith("NO-TORCH"), out[:200]
    assert "--resume" in out and "--force" in out
    parser_actions = [a for a in train.build_parser()._actions if a.dest != "help"]
    missing = [a.dest for a in parser_actions if not a.help]
    assert not missing, f"options without help text: {missing}"


def _args(out: Path, *extra: str) -> list[str]:
    return ["--data-root", str(out / "nodata"), "--train-split", str(out / "nosplit"), "--out", str(out), *extra]


def test_existing_run_dir_is_refused_without_resume_or_force(tmp_path: Path, capsys) -> None:
    (tmp_path / "log.csv").write_text("step,total\n1,0.5\n")
    (tmp_path / "best.ckpt").write_bytes(b"old")
    assert train.main(_args(tmp_path)) == 2
    err = capsys.readouterr().err
    assert str(tmp_path) in err and "--resume" in err and "--force" in err and "log.csv" in err
    assert (tmp_path / "log.csv").read_text().startswith("step")  # untouched
    # --force: the old best checkpoint goes (the run itself then fails on the missing data)
    assert train.guard_run_dir(train.parse_args(_args(tmp_path, "--force"))) is None
    assert not (tmp_path / "best.ckpt").exists()
    assert train.guard_run_dir(train.parse_args(_args(tmp_path, "--resume"))) is None
    assert train.guard_run_dir(train.parse_args(_args(tmp_path / "new"))) is None


@pytest.fixture()
def tiny_model() -> tuple[torch.nn.Module, Config]:
    torch.manual_seed(0)
    cfg = Config.preset("tiny")
    cfg.pretrained = ""
    return build_model(cfg).eval(), cfg


def test_checkpoint_mode_is_that_of_a_plain_file(tmp_path: Path, tiny_model) -> None:
    model, cfg = tiny_model
    old = os.umask(0o022)
    try:
        path = save_checkpoint(tmp_path / "a.ckpt", model, cfg, step=3)
    finally:
        os.umask(old)
    assert stat.S_IMODE(path.stat().st_mode) == 0o644
    assert [p.name for p in tmp_path.iterdir()] == ["a.ckpt"]  # no temporary left


def test_weights_only_export_is_safetensors_with_config(tmp_path: Path, tiny_model, capsys) -> None:
    model, cfg = tiny_model
    ckpt = save_checkpoint(tmp_path / "a.ckpt", model, cfg, step=7)
    out = tmp_path / "w.safetensors"
    assert export.main(["--checkpoint", str(ckpt), "--weights-only", "--out", str(out)]) == 0
    assert "safetensors" in capsys.readouterr().out
    from safetensors.torch import load_file

    plain = load_file(str(out))  # no pickle involved
    ref = model.state_dict()
    assert plain.keys() == ref.keys()
    assert all(torch.equal(plain[k], ref[k]) for k in ref)
    _, wcfg, meta = load_weights(out)
    assert wcfg.to_dict() == cfg.to_dict() and meta["step"] == 7
    again, _, _ = model_from_checkpoint(out)
    x = torch.rand(1, 3, 64, 192)
    from planedepth_train.rectify import full_grid

    with torch.no_grad():
        a, b = model(x, full_grid(1, 64, 192)), again(x, full_grid(1, 64, 192))
    assert all(torch.equal(p, q) for p, q in zip(a, b))


def test_weights_file_errors_name_the_file(tmp_path: Path) -> None:
    bad = tmp_path / "bad.safetensors"
    bad.write_bytes(b"not a safetensors file at all")
    with pytest.raises(ValueError, match="bad.safetensors"):
        load_weights(bad)
    from safetensors.torch import save_file

    foreign = tmp_path / "foreign.safetensors"
    save_file({"x": torch.zeros(2)}, str(foreign))
    with pytest.raises(ValueError, match="foreign.safetensors.*no planedepth config"):
        load_weights(foreign)


def test_export_verifies_once_and_prints_no_library_noise(tmp_path: Path) -> None:
    out = tmp_path / "m.onnx"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "planedepth_train.export",
            "--random-init",
            "tiny",
            "--out",
            str(out),
            "--width",
            "128",
            "--height",
            "64",
        ],
        capture_output=True,
        text=True,
        check=True,
        env={**os.environ, "OMP_NUM_THREADS": "1"},
    )
    text = r.stdout + r.stderr
    assert text.count("verify:") == 1, text
    for noise in ("UserWarning", "Matplotlib", "font cache", "Warning:"):
        assert noise not in text, text
    import onnx

    meta = {p.key: p.value for p in onnx.load(str(out), load_external_data=False).metadata_props}
    assert meta["planedepth.training_data"] == "none"  # random init


def test_training_data_is_recorded_for_the_export(tmp_path: Path) -> None:
    from planedepth_train.trainer import training_data

    assert training_data(tmp_path) == "unknown"
    (tmp_path / "synth_config.json").write_text("{}")
    assert training_data(tmp_path) == "synthetic"
    args = export.parse_args(["--checkpoint", "c.ckpt", "--out", "m.onnx"])
    assert export.training_data(args, {"training_data": "synthetic"}) == "synthetic"
    assert export.training_data(args, {}) == "unknown"
    official = export.parse_args(["--official-weights", "dir", "--out", "m.onnx"])
    assert export.training_data(official, {}) == "kitti"


def test_curves_mark_few_points_and_say_no_validation() -> None:
    rows = [{"step": "1", "total": "0.9", "mll": "0.8"}, {"step": "2", "total": "0.7", "mll": "0.6"}]
    fig = curve_figure(rows)
    loss_ax, val_ax = fig.axes
    assert {line.get_marker() for line in loss_ax.lines} == {"o"}
    assert not val_ax.lines and "no validation" in " ".join(t.get_text() for t in val_ax.texts)
    many = [{"step": str(i), "total": "1", "val_abs_rel": "0.3"} for i in range(MARKER_MAX_POINTS + 5)]
    fig = curve_figure(many)
    loss_ax, val_ax = fig.axes
    assert loss_ax.lines[0].get_marker() in (None, "None", "")
    assert len(val_ax.lines) == 1 and not val_ax.texts
