"""Network shapes and ranges, pretrained loading and checkpoint round trips."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from planedepth_train.checkpoint import load_checkpoint, model_from_checkpoint, save_checkpoint
from planedepth_train.config import Config
from planedepth_train.models import build_model
from planedepth_train.rectify import full_grid

torch.set_num_threads(1)
H, W = 64, 160


def small(name: str, *extra: str) -> Config:
    return Config.preset(name).override([f"width={W}", f"height={H}", *extra])


@pytest.mark.parametrize("name", ["tiny", "paper"])
def test_heads_shapes_and_ranges(name: str) -> None:
    torch.manual_seed(0)
    cfg = small(name)
    model = build_model(cfg).eval()
    x = torch.rand(2, 3, H, W)
    with torch.no_grad():
        logits, sigma, residual = model(x, full_grid(2, H, W))
    assert logits.shape == sigma.shape == (2, 63, H, W) and residual.shape == (2, 63)
    assert float(sigma.min()) >= 0.01 and float(sigma.max()) <= 1.0
    assert float(residual.abs().max()) < 0.5
    assert (model.decoder.aspp is not None) == (name == "paper")


def test_npe_makes_the_output_depend_on_the_grid() -> None:
    torch.manual_seed(0)
    model = build_model(small("tiny")).eval()
    x = torch.rand(1, 3, H, W)
    g = full_grid(1, H, W)
    with torch.no_grad():
        a = model(x, g)[0]
        b = model(x, g * 0.5)[0]
    assert not torch.allclose(a, b)
    no_npe = build_model(small("tiny", "use_npe=false")).eval()
    with torch.no_grad():
        assert torch.equal(no_npe(x, g)[0], no_npe(x, g * 0.5)[0])


def test_vertical_only_has_49_channels() -> None:
    model = build_model(small("tiny", "planes=vertical-only")).eval()
    with torch.no_grad():
        logits, _, residual = model(torch.rand(1, 3, H, W), full_grid(1, H, W))
    assert logits.shape[1] == 49 and residual.shape[1] == 49


def test_pretrained_torchvision_state_dict(tmp_path: Path) -> None:
    from torchvision.models import resnet18

    torch.manual_seed(3)
    ref = resnet18(weights=None)
    path = tmp_path / "resnet18.pth"
    torch.save(ref.state_dict(), path)
    model = build_model(small("tiny", f"pretrained={path}"))
    assert torch.equal(model.encoder.encoder.conv1.weight, ref.conv1.weight)
    assert torch.equal(model.encoder.encoder.layer4[1].bn2.running_var, ref.layer4[1].bn2.running_var)
    with pytest.raises(FileNotFoundError, match="missing.pth"):
        build_model(small("tiny", f"pretrained={tmp_path / 'missing.pth'}"))
    torch.save({"conv1.weight": torch.zeros(1)}, tmp_path / "bad.pth")
    with pytest.raises((ValueError, RuntimeError)):
        build_model(small("tiny", f"pretrained={tmp_path / 'bad.pth'}"))


def test_checkpoint_round_trip(tmp_path: Path) -> None:
    torch.manual_seed(0)
    cfg = small("tiny")
    model = build_model(cfg)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    path = save_checkpoint(tmp_path / "run" / "last.ckpt", model, cfg, step=12, epoch=3, optimizer=opt)
    state = load_checkpoint(path)
    assert {"model", "config", "stage", "step", "epoch", "optimizer", "scheduler", "rng", "version"} <= set(state)
    assert not list((tmp_path / "run").glob("*.tmp"))
    loaded, cfg2, meta = model_from_checkpoint(path)
    assert cfg2 == cfg and meta["step"] == 12 and meta["epoch"] == 3 and meta["stage"] == 1
    assert not loaded.training
    x, g = torch.rand(1, 3, H, W), full_grid(1, H, W)
    with torch.no_grad():
        for a, b in zip(model.eval()(x, g), loaded(x, g)):
            assert torch.equal(a, b)
    (tmp_path / "junk.ckpt").write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="junk.ckpt"):
        load_checkpoint(tmp_path / "junk.ckpt")


def test_denseaspp_is_the_official_function() -> None:
    """The official ASPP_3 applies ReLU(inplace=True) to its input: later blocks and the final
    1x1 see ReLU(x) concatenated, not x. Pinned against a functional spelling of that graph."""
    import torch.nn.functional as F

    from planedepth_train.models.denseaspp import DenseASPP

    torch.manual_seed(0)
    aspp = DenseASPP(channels=16, mid=8, growth=4).eval()
    for m in aspp.modules():  # non-trivial BatchNorm statistics
        if isinstance(m, torch.nn.BatchNorm2d):
            m.running_mean.uniform_(-0.5, 0.5)
            m.running_var.uniform_(0.5, 2.0)
            m.weight.data.uniform_(0.5, 1.5)
            m.bias.data.uniform_(-0.2, 0.2)
    x = torch.randn(2, 16, 12, 20)  # about half negative

    def bn(t: torch.Tensor, m: torch.nn.BatchNorm2d) -> torch.Tensor:
        return F.batch_norm(t, m.running_mean, m.running_var, m.weight, m.bias, False, 0.0, m.eps)

    def official(inp: torch.Tensor) -> torch.Tensor:
        feature = F.relu(inp)  # ASPP_3's relu1 is in place: the input itself is rectified
        for i, block in enumerate(aspp.blocks):
            layers = list(block)
            h = feature if i == 0 else F.relu(bn(feature, layers[0]))
            conv1, norm2, conv2 = (layers[1], layers[2], layers[4]) if i == 0 else (layers[2], layers[3], layers[5])
            h = conv2(F.relu(bn(conv1(h), norm2)))
            feature = torch.cat([h, feature], dim=1)
        return aspp.project[1](feature)

    with torch.no_grad():
        got = aspp(x)
        want = official(x)
        assert torch.equal(aspp(F.relu(x)), got)
    assert float((got - want).abs().max()) <= 1e-6 * float(want.abs().max())
    # the previous behaviour (x concatenated) is measurably different
    with torch.no_grad():
        feature = x
        for block in aspp.blocks:
            feature = torch.cat([block(feature), feature], dim=1)
        old = aspp.project(feature)
    assert float((old - got).abs().max()) > 1e-2
