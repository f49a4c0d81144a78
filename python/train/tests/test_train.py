"""A tiny model overfits one stereo pair; the entry point rejects bad input cleanly."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from planedepth_train.config import Config
from planedepth_train.data import StereoDataset
from planedepth_train.losses import stereo_objective
from planedepth_train.models import build_model
from planedepth_train.train import main
from planedepth_train.trainer import validate
from tests.reference.toy_stereo import write_toy_stereo

torch.set_num_threads(1)


def test_tiny_model_overfits_one_pair(tmp_path: Path) -> None:
    torch.manual_seed(0)
    disparity = 6
    split = write_toy_stereo(tmp_path, n_frames=1, height=64, width=160, disparity=disparity)
    cfg = Config.preset("tiny").override(["width=160", "height=64"])
    item = StereoDataset(tmp_path, split, cfg, augment=False)[0]
    batch = {k: v[None] for k, v in item.items()}
    model = build_model(cfg)
    untrained = validate(model, cfg, tmp_path, split, torch.device("cpu"))
    opt = torch.optim.Adam(model.parameters(), lr=5e-4, betas=(cfg.beta1, cfg.beta2))
    losses = []
    for _ in range(25):
        out = stereo_objective(model, batch, cfg)
        opt.zero_grad()
        out.total.backward()
        opt.step()
        losses.append(float(out.total.detach()))
    first, last = losses[0], losses[-1]
    assert last <= first - 0.5 * abs(first), losses
    # and it learnt the right geometry: the composed disparity is the true shift
    c0 = int(0.2 * 160)
    disp = out.disp.detach()[0, 0, :, c0:-disparity]
    assert abs(float(disp.mean()) - disparity) < 0.1 * disparity, float(disp.mean())
    # validation (eval protocol against the dense GT PNG) sees it too
    trained = validate(model, cfg, tmp_path, split, torch.device("cpu"))
    assert untrained is not None and trained is not None
    assert trained < 0.15 < untrained, (untrained, trained)
    assert model.training  # validate restores the mode


@pytest.mark.parametrize("extra", [["--photometric", "l1"], ["--planes", "vertical-only"]])
def test_ablation_switches_run(tmp_path: Path, extra: list[str]) -> None:
    split = write_toy_stereo(tmp_path / "data", n_frames=2, height=48, width=120, disparity=3)
    rc = main(
        [
            "--config",
            "tiny",
            "--data-root",
            str(tmp_path / "data"),
            "--train-split",
            str(split),
            "--out",
            str(tmp_path / "run"),
            "--steps",
            "1",
            *extra,
            "width=128",
            "height=64",
            "batch_size=2",
            "log_every=1",
        ]
    )
    assert rc == 0
    cfg = (tmp_path / "run" / "config.json").read_text()
    assert ('"photometric": "l1"' in cfg) or ('"planes": "vertical-only"' in cfg)
    assert (tmp_path / "run" / "last.ckpt").is_file() and (tmp_path / "run" / "curves.png").is_file()


def test_bad_inputs_fail_with_a_message(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    base = ["--config", "tiny", "--data-root", str(tmp_path), "--out", str(tmp_path / "run")]
    assert main([*base, "--train-split", str(tmp_path / "nope.txt")]) == 2
    assert "nope.txt" in capsys.readouterr().err
    split = tmp_path / "s.txt"
    split.write_text("a/b 0 l\n")
    assert main([*base, "--train-split", str(split), "--steps", "1", "width=128", "height=64", "batch_size=2"]) == 2
    assert "image_02/data/0000000000.png" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()  # nothing written before the data is known to be there
    assert main([*base, "--train-split", str(split), "wdth=128"]) == 2
    assert "unknown config key 'wdth'" in capsys.readouterr().err
    assert not (tmp_path / "run" / "last.ckpt").exists()


def test_stage2_from_stage1_uses_the_configured_lr_and_integer_milestones(tmp_path: Path) -> None:
    from planedepth_train.checkpoint import load_checkpoint
    from planedepth_train.logging_utils import read_csv

    data = tmp_path / "data"
    split = write_toy_stereo(data, n_frames=2, height=64, width=128, disparity=3)
    base = ["--config", "tiny", "--data-root", str(data), "--train-split", str(split), "log_every=1"]
    assert main([*base, "--out", str(tmp_path / "s1"), "--steps", "1", "width=128", "height=64", "batch_size=2"]) == 0
    s1 = load_checkpoint(tmp_path / "s1" / "last.ckpt")
    # pretend stage 1 ended with a decayed LR: the official loader would silently keep it
    s1["optimizer"]["param_groups"][0]["lr"] = 1e-7
    torch.save(s1, tmp_path / "s1" / "decayed.ckpt")
    rc = main(
        [
            *base,
            "--stage",
            "2",
            "--out",
            str(tmp_path / "s2"),
            "--steps",
            "3",
            "--init-from",
            str(tmp_path / "s1" / "decayed.ckpt"),
            "width=128",
            "height=64",
            "batch_size=2",
            "milestones=1",
        ]
    )
    assert rc == 0
    rows = read_csv(tmp_path / "s2" / "log.csv")
    lr2 = Config.preset("tiny").lr / 4  # stage 2 preset: lr / 4 (official 1e-4 -> 2.5e-5)
    # 2 pairs, 1 per step: epoch 1 ends after step 2, then milestone 1 halves the LR
    assert [float(r["lr"]) for r in rows] == pytest.approx([lr2, lr2, lr2 / 2])
    s2 = load_checkpoint(tmp_path / "s2" / "last.ckpt")
    assert s2["stage"] == 2 and s2["config"]["do_crop"] is False


def test_empty_validation_split_is_said_and_the_curves_say_no_validation(tmp_path: Path, caplog) -> None:
    split = write_toy_stereo(tmp_path / "data", n_frames=2, height=48, width=120, disparity=3)
    empty = tmp_path / "empty_val.txt"
    empty.write_text("\n")
    with caplog.at_level("WARNING", logger="planedepth_train"):
        rc = main(
            [
                "--config",
                "tiny",
                "--data-root",
                str(tmp_path / "data"),
                "--train-split",
                str(split),
                "--val-split",
                str(empty),
                "--out",
                str(tmp_path / "run"),
                "--steps",
                "1",
                "width=128",
                "height=64",
                "batch_size=2",
                "log_every=1",
            ]
        )
    assert rc == 0
    said = [r.getMessage() for r in caplog.records if "no validation" in r.getMessage()]
    assert said and str(empty) in said[0] and "empty" in said[0], caplog.text
    assert not (tmp_path / "run" / "best.ckpt").exists()
    assert (tmp_path / "run" / "curves.png").is_file()
