"""Speed switches (speed.py, schedule.setup_optim): each keeps the numbers, or a stated tolerance."""

from __future__ import annotations

import torch

from planedepth_train import speed
from planedepth_train.config import Config
from planedepth_train.losses import stereo_objective
from planedepth_train.models import build_model
from planedepth_train.rectify import crop_grid, full_grid
from planedepth_train.schedule import setup_optim


def _cfg(*over: str) -> Config:
    return Config.preset("tiny").override(["width=64", "height=64", "d_min=0.6", "d_max=60", *over])


def _batch() -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(1)
    return {
        "aug_l": torch.rand(2, 3, 64, 64, generator=g),
        "color_l": torch.rand(2, 3, 64, 64, generator=g),
        "color_r": torch.rand(2, 3, 64, 64, generator=g),
        "grid": torch.stack([crop_grid(100, 200, 30, 20, 64, 64), full_grid(1, 64, 64)[0]]),
    }


def test_fused_adam_equals_the_reference_adam() -> None:
    params = []
    for kernel in ("reference", "fused"):
        torch.manual_seed(0)
        model = build_model(_cfg())
        opt, _ = setup_optim(model, _cfg(f"kernel={kernel}"))
        assert bool(opt.defaults.get("fused")) == (kernel == "fused")
        g = torch.Generator().manual_seed(2)
        for _ in range(5):
            for p in model.parameters():
                p.grad = torch.randn(p.shape, generator=g)
            opt.step()
        params.append(torch.cat([p.detach().flatten() for p in model.parameters()]))
    assert (params[0] - params[1]).abs().max() < 1e-6


def test_auto_threads_rule(monkeypatch) -> None:
    monkeypatch.setattr(speed, "usable_cores", lambda: 2)
    assert speed.auto_threads(load=0.0) == 2
    assert speed.auto_threads(load=0.6) == 1
    assert speed.auto_threads(load=5.0) == 1  # never below one
    monkeypatch.setattr(speed, "usable_cores", lambda: 16)
    assert speed.auto_threads(load=3.4) == 13


def test_busy_cores_reads_the_cpu_line_of_proc_stat(tmp_path, monkeypatch) -> None:
    stat = tmp_path / "stat"
    # user nice system idle iowait irq softirq steal: busy 10+0+5+0+0+5 = 20 (steal counts), total 100
    stat.write_text("cpu  10 0 5 70 10 0 0 5 0 0\ncpu0 1 2 3 4 5 6 7 8 0 0\n")
    assert speed.cpu_times(stat) == (20, 100)
    snapshots = iter(["cpu  10 0 5 70 10 0 0 5 0 0\n", "cpu  160 0 5 120 10 0 0 5 0 0\n"])
    monkeypatch.setattr(speed.time, "sleep", lambda s: stat.write_text(next(snapshots)))
    stat.write_text(next(snapshots))
    monkeypatch.setattr(speed.os, "cpu_count", lambda: 2)
    # between the samples: 150 busy of 200 ticks on 2 cores = 1.5 busy cores
    assert speed.busy_cores(0.5, stat) == 1.5
    for bad in ["", "intr 1 2 3\n", "cpu  a b c d e\n"]:
        stat.write_text(bad)
        assert speed.cpu_times(stat) is None
    assert speed.cpu_times(tmp_path / "missing") is None


def test_auto_threads_falls_back_to_the_load_average(monkeypatch) -> None:
    monkeypatch.setattr(speed, "usable_cores", lambda: 2)
    monkeypatch.setattr(speed, "busy_cores", lambda: 0.2)
    monkeypatch.setattr(speed.os, "getloadavg", lambda: (1.8, 1.0, 0.5))
    assert speed.auto_threads() == 2  # measured now: idle, whatever the lagging average says
    monkeypatch.setattr(speed, "busy_cores", lambda: None)
    assert speed.auto_threads() == 1  # no /proc/stat: the load average


def test_spans_count_the_outer_part_only() -> None:
    spans = speed.Spans()
    with speed.recording(spans):
        with speed.span("teacher"):
            with speed.span("encoder"):
                sum(range(1000))
        with speed.span("encoder"):
            pass
    assert set(spans.total) == {"teacher", "encoder"}
    assert spans.total["teacher"] > 0
    with speed.span("nothing"):  # no recording: a no-op
        pass
    assert "nothing" not in spans.total


def test_autocast_rule(monkeypatch) -> None:
    cpu = torch.device("cpu")
    monkeypatch.setattr(speed, "native_bf16_cpu", lambda: False)
    assert not speed.use_bf16("auto", cpu) and speed.use_bf16("on", cpu) and not speed.use_bf16("off", cpu)
    monkeypatch.setattr(speed, "native_bf16_cpu", lambda: True)
    assert speed.use_bf16("auto", cpu)
    assert speed.use_bf16("auto", torch.device("cuda")) and not speed.use_bf16("off", torch.device("cuda"))


def test_bf16_autocast_loss_close_to_fp32() -> None:
    """bf16 autocast (emulated where the CPU lacks it) moves the loss by < 1e-3 relative: the heads
    run in fp32 and the losses on fp32 outputs (measured 1.4e-5 at 192x64, docs/training.md)."""
    torch.manual_seed(0)
    model = build_model(_cfg())
    losses = {}
    for ac in ("off", "on"):
        out = stereo_objective(model, _batch(), _cfg(f"autocast={ac}"))
        assert out.disp.dtype == torch.float32
        losses[ac] = float(out.total.detach())
    assert abs(losses["on"] - losses["off"]) / abs(losses["off"]) < 1e-3
    assert losses["on"] != losses["off"]  # it did run in bf16


def test_channels_last_keeps_the_outputs() -> None:
    torch.manual_seed(0)
    model = build_model(_cfg()).eval()
    b = _batch()
    with torch.no_grad():
        ref = model(b["aug_l"], b["grid"])
        net = speed.prepare_model(model, "on", "off", torch.device("cpu"))
        out = net(b["aug_l"].contiguous(memory_format=torch.channels_last), b["grid"])
    for r, o in zip(ref, out):
        assert torch.allclose(r, o, rtol=1e-4, atol=1e-5)


def test_fast_heads_equal_official_heads():
    """The fast heads (pool before the residual head's first 1x1 conv, clamp_min for sigma) give
    the official heads' outputs and gradients to float rounding while training, and exactly the
    official graph in evaluation."""
    from planedepth_train.models.heads import PlaneHeads

    torch.manual_seed(0)
    ref, fast = PlaneHeads(16, 9, True, fast=False), PlaneHeads(16, 9, True, fast=True)
    fast.load_state_dict(ref.state_dict())
    x = torch.randn(2, 16, 8, 12) * 4  # large enough that some sigmas clamp at 0.01
    weights = [torch.randn(2, 9, 8, 12), torch.randn(2, 9, 8, 12), torch.randn(2, 9)]
    results = []
    for heads in (ref, fast):
        xi = x.clone().requires_grad_()
        outs = heads(xi)
        sum((o * w).sum() for o, w in zip(outs, weights)).backward()
        results.append([o.detach() for o in outs] + [xi.grad] + [p.grad for p in heads.parameters()])
    assert (results[0][1] == 0.01).any()
    for a, b in zip(*results):
        assert torch.allclose(a, b, rtol=1e-5, atol=1e-6 * float(b.abs().max()))
    ref.eval(), fast.eval()
    with torch.no_grad():
        for a, b in zip(ref(x), fast(x)):
            assert torch.equal(a, b)
