"""bench/learn's controls 3 and 4: every variant is a valid config, and the pretext encoder of a
checkpoint is exactly the encoder a new model starts from (`pretrained=PATH`)."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from bench.learn import pretext
from bench.learn.variants import BASE, TABLES, VARIANTS
from planedepth_train.checkpoint import save_checkpoint
from planedepth_train.config import Config
from planedepth_train.models import build_model


@pytest.mark.parametrize("name", sorted(VARIANTS))
def test_every_variant_is_a_valid_tiny_config(name: str, tmp_path: Path) -> None:
    over = [o.replace("{pretext}", str(tmp_path / "enc.pt")) for o in VARIANTS[name][0]]
    cfg = Config.preset("tiny").override(BASE + over).validate()
    # The plane range in metres is BASE's at every resolution: d / width is the same.
    assert cfg.d_max / cfg.width == pytest.approx(90 / 192)
    assert cfg.d_min / cfg.width == pytest.approx(0.6 / 192)
    # ... and so is the crop's share of the 640-wide frame, f_s = width / (640 * scale).
    assert cfg.width / (640 * cfg.scale_max) == pytest.approx(192 / (640 * 0.88), rel=1e-3)
    assert cfg.width / (640 * cfg.scale_min) == pytest.approx(192 / (640 * 0.44), rel=1e-3)


def test_every_table_names_known_variants() -> None:
    assert TABLES["resolution"] == ["op", "res320", "res640", "wide"]
    assert TABLES["init"] == ["op", "init_sup", "sup"]
    assert all(v in VARIANTS for table in TABLES.values() for v in table)


def test_the_pretext_encoder_is_what_the_new_model_starts_from(tmp_path: Path) -> None:
    cfg = Config.preset("tiny").override(BASE)
    torch.manual_seed(3)
    donor = build_model(cfg)
    ckpt = save_checkpoint(tmp_path / "sup" / "last.ckpt", donor, cfg, step=5)
    enc = pretext.write_pretext(ckpt, tmp_path / "pretext" / "sup_encoder.pt")
    torch.manual_seed(4)
    fresh = build_model(cfg.override([f"pretrained={enc}"]))
    for k, v in donor.encoder.state_dict().items():
        assert torch.equal(fresh.encoder.state_dict()[k], v), k
    # The decoder does not come along: it is the new model's own random init.
    k = next(iter(donor.decoder.state_dict()))
    assert not torch.equal(fresh.decoder.state_dict()[k], donor.decoder.state_dict()[k])
    assert sorted(p.name for p in enc.parent.iterdir()) == ["sup_encoder.pt"], "no temporaries left"


def test_a_missing_pretext_checkpoint_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(SystemExit, match="train the `sup` variant first"):
        pretext.write_pretext(tmp_path / "runs" / "sup_s5" / "last.ckpt", tmp_path / "enc.pt")
