"""Run-time speed settings of training: threads, bf16 autocast, channels_last, torch.compile,
and optional per-part timing spans (bench/train). None of them changes what is computed, except
bf16 autocast (a stated tolerance, docs/training.md "Speed").

Rules (`auto`), chosen from measurements on 2-core CPU machines and the usual GPU practice:
- threads: the cores this process may use minus the load that other processes already put on
  the machine, at least 1. The load is the number of busy cores over a half-second sample of
  /proc/stat at start (the 1-minute load average where that cannot be read: it lags, so right
  after other work has ended it still reports that work and picks 1 thread on an idle
  machine). With other load, more torch threads than free cores make every step wait on
  preempted threads (bench/train, tiny@192x64 at load 4-5: 7.0 s/step with 2 threads,
  1.05 s with 1). The loader workers are not counted: they sleep most of the step (quiet
  2-core machine, one worker: 0.47 s/step with 2 threads, 0.64 s with 1).
- autocast bf16: on CUDA, and on CPUs with native bf16 arithmetic (AMX or AVX-512 BF16 in
  /proc/cpuinfo); fp32 elsewhere (emulated bf16 is slower than fp32).
- channels_last and torch.compile of the network (and, on CUDA, of the tensor version of the
  fused likelihood, `warp_fast.TensorRowOps(compiled=True)`): on CUDA only. On the AVX2 CPU they were not
  faster for the ResNet-18/-50 networks here, and compiling costs 1-2 minutes per shape.
"""

from __future__ import annotations

import contextlib
import os
import time
from collections import defaultdict
from collections.abc import Iterator
from pathlib import Path

import torch
from torch import nn

SWITCHES = ("auto", "on", "off")


def cpu_flags() -> set[str]:
    """The flags of the first processor in /proc/cpuinfo (empty where there is none)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("flags"):
                return set(line.split(":", 1)[1].split())
    except OSError:
        pass
    return set()


def native_bf16_cpu() -> bool:
    """True when the CPU computes bf16 natively (AMX-BF16 or AVX-512 BF16)."""
    flags = cpu_flags()
    return bool({"amx_bf16", "avx512_bf16"} & flags)


def usable_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def cpu_times(stat: Path = Path("/proc/stat")) -> tuple[int, int] | None:
    """(busy, total) clock ticks of all CPUs together from the `cpu` line of /proc/stat (busy =
    everything but idle and iowait; steal counts as busy: another guest had the core), or None
    where the file cannot be read or parsed."""
    try:
        first = stat.read_text().split("\n", 1)[0].split()
        ticks = [int(x) for x in first[1:9]]  # user nice system idle iowait irq softirq steal
    except (OSError, ValueError):
        return None
    if not first or first[0] != "cpu" or len(ticks) < 5:
        return None
    return sum(ticks) - ticks[3] - ticks[4], sum(ticks)


def busy_cores(sample_s: float = 0.5, stat: Path = Path("/proc/stat")) -> float | None:
    """How many cores were busy over the next `sample_s` seconds (this process sleeps meanwhile,
    so it is the others' load), or None where /proc/stat is unavailable."""
    before = cpu_times(stat)
    time.sleep(sample_s)
    after = cpu_times(stat)
    if before is None or after is None or after[1] <= before[1]:
        return None
    return (os.cpu_count() or 1) * (after[0] - before[0]) / (after[1] - before[1])


def auto_threads(load: float | None = None) -> int:
    """The `threads=0` rule: usable cores - other load (rounded), at least 1. The load is
    measured now (`busy_cores`), else the 1-minute load average, else 0."""
    if load is None:
        load = busy_cores()
    if load is None:
        try:
            load = os.getloadavg()[0]
        except OSError:
            load = 0.0
    return max(1, usable_cores() - int(round(load)))


def switch_on(value: str, auto: bool) -> bool:
    """Whether a speed switch (`auto` | `on` | `off`) is on; `auto` gives the rule's answer `auto`."""
    return auto if value == "auto" else value == "on"


def use_bf16(value: str, device: torch.device) -> bool:
    """Whether the network runs under bf16 autocast (`autocast` = auto | on | off)."""
    return switch_on(value, device.type == "cuda" or (device.type == "cpu" and native_bf16_cpu()))


def autocast(value: str, device: torch.device) -> contextlib.AbstractContextManager:
    """bf16 autocast of the network forward, or a no-op."""
    if use_bf16(value, device):
        return torch.autocast(device_type=device.type, dtype=torch.bfloat16)
    return contextlib.nullcontext()


def prepare_model(model: nn.Module, channels_last: str, compile_net: str, device: torch.device) -> nn.Module:
    """channels_last memory format and torch.compile (each auto | on | off) of the network.
    Returns the module to call (the compiled wrapper, or the model itself)."""
    cuda = device.type == "cuda"
    if switch_on(channels_last, cuda):
        model.to(memory_format=torch.channels_last)
    if switch_on(compile_net, cuda):
        return torch.compile(model)  # type: ignore[return-value]
    return model


class Spans:
    """Wall time per named part (seconds, summed), with CUDA synchronisation when needed.
    A part opened inside another one counts in the outer part only (e.g. the teacher's network)."""

    def __init__(self, device: torch.device | None = None) -> None:
        self.total: dict[str, float] = defaultdict(float)
        self.cuda = device is not None and device.type == "cuda"
        self.depth = 0

    @contextlib.contextmanager
    def __call__(self, name: str) -> Iterator[None]:
        self.depth += 1
        if self.depth > 1:
            try:
                yield
            finally:
                self.depth -= 1
            return
        if self.cuda:
            torch.cuda.synchronize()
        t = time.perf_counter()
        try:
            yield
        finally:
            if self.cuda:
                torch.cuda.synchronize()
            self.total[name] += time.perf_counter() - t
            self.depth -= 1


_ACTIVE: list[Spans] = []


@contextlib.contextmanager
def recording(spans: Spans) -> Iterator[Spans]:
    """Record the `span(...)` parts of the training code into `spans` while inside."""
    _ACTIVE.append(spans)
    try:
        yield spans
    finally:
        _ACTIVE.pop()


def span(name: str) -> contextlib.AbstractContextManager:
    """A timed part when a `recording` is active, else a no-op."""
    return _ACTIVE[-1](name) if _ACTIVE else contextlib.nullcontext()
