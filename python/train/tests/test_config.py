"""Config presets, stage presets, overrides and (de)serialisation."""

from __future__ import annotations

import json

import pytest

from planedepth_train.config import Config, ConfigError


def test_presets() -> None:
    paper = Config.preset("paper")
    assert (paper.encoder_layers, paper.use_denseaspp, paper.use_npe) == (50, True, True)
    assert (paper.width, paper.height, paper.n_planes, paper.lr, paper.milestones) == (640, 192, 63, 1e-4, (30, 40))
    assert (paper.lambda_pc, paper.lambda_smooth, paper.beta1, paper.beta2) == (0.1, 0.04, 0.5, 0.999)
    tiny = Config.preset("tiny")
    assert (tiny.encoder_layers, tiny.use_denseaspp, tiny.n_planes) == (18, False, 63)
    with pytest.raises(ConfigError, match="unknown config preset 'huge'"):
        Config.preset("huge")


def test_stage_presets() -> None:
    s2 = Config.preset("paper").with_stage(2)
    assert (s2.width, s2.height, s2.do_crop, s2.flip_right, s2.lr, s2.epochs) == (1280, 384, False, True, 2.5e-5, 1)
    s3 = Config.preset("paper").with_stage(3)
    assert (s3.batch_size, s3.lr, s3.epochs, s3.milestones, s3.flip_right) == (4, 2e-5, 10, (5,), False)
    with pytest.raises(ConfigError):
        Config.preset("paper").with_stage(4)


def test_overrides_are_typed() -> None:
    c = Config.preset("tiny").override(["lr=5e-5", "milestones=3,7", "use_npe=false", "photometric=l1", "width=320"])
    assert (c.lr, c.milestones, c.use_npe, c.photometric, c.width) == (5e-5, (3, 7), False, "l1", 320)
    assert Config.preset("tiny").override(["milestones="]).milestones == ()
    with pytest.raises(ConfigError, match="unknown config key 'lrr'"):
        Config.preset("tiny").override(["lrr=1"])
    with pytest.raises(ConfigError, match="bad value 'abc' for width"):
        Config.preset("tiny").override(["width=abc"])
    with pytest.raises(ConfigError, match="not key=value"):
        Config.preset("tiny").override(["width"])
    with pytest.raises(ConfigError, match="multiples of 32 and >= 64"):
        Config.preset("tiny").override(["height=32"]).validate()
    with pytest.raises(ConfigError, match="multiples of 32"):
        Config.preset("tiny").override(["width=100"]).validate()
    with pytest.raises(ConfigError, match="photometric"):
        Config.preset("tiny").override(["photometric=ssim"]).validate()


def test_dict_round_trip_through_json() -> None:
    c = Config.preset("paper").with_stage(2).override(["seed=7"])
    back = Config.from_dict(json.loads(json.dumps(c.to_dict())))
    assert back == c
    with pytest.raises(ConfigError, match="unknown config keys"):
        Config.from_dict({**c.to_dict(), "bogus": 1})
