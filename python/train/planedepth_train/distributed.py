"""DDP under `torchrun` (official: 4 GPUs, SyncBatchNorm): gloo on CPU, nccl on GPU.

On GPU, BatchNorm layers become `torch.nn.SyncBatchNorm`. PyTorch's SyncBatchNorm refuses CPU
tensors, so on CPU (gloo) they become `AllReduceBatchNorm2d`: the same batch statistics over
all processes, computed with a differentiable all-reduce of (sum, sum of squares, count).
Without it K CPU processes would normalise with per-process statistics and differ from one
process on the same global batch.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

import torch
import torch.distributed as dist
from torch import nn


@dataclass
class DistEnv:
    """Where this process sits in the job."""

    rank: int = 0
    world: int = 1
    local_rank: int = 0
    device: torch.device = torch.device("cpu")

    @property
    def is_main(self) -> bool:
        return self.rank == 0

    @property
    def distributed(self) -> bool:
        return self.world > 1


def init_distributed(device: str = "auto") -> DistEnv:
    """Read torchrun's environment; start the process group when WORLD_SIZE > 1."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    local = int(os.environ.get("LOCAL_RANK", "0"))
    use_cuda = torch.cuda.is_available() if device == "auto" else device.startswith("cuda")
    if use_cuda:
        dev = torch.device("cuda", local)
        torch.cuda.set_device(dev)
    else:
        dev = torch.device("cpu")
    if world > 1 and not dist.is_initialized():
        dist.init_process_group(backend="nccl" if use_cuda else "gloo")
    return DistEnv(rank, world, local, dev)


def cleanup(env: DistEnv) -> None:
    """Tear the process group down."""
    if env.distributed and dist.is_initialized():
        dist.destroy_process_group()


class AllReduceBatchNorm2d(nn.BatchNorm2d):
    """BatchNorm2d whose training statistics span all processes (CPU/gloo SyncBatchNorm)."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if not self.training or not dist.is_initialized() or dist.get_world_size() == 1:
            return super().forward(x)
        from torch.distributed.nn.functional import all_reduce

        c = x.shape[1]
        count = torch.full((1,), x.numel() / c, dtype=x.dtype, device=x.device)
        stats = torch.cat([x.sum(dim=(0, 2, 3)), (x * x).sum(dim=(0, 2, 3)), count])
        stats = all_reduce(stats)
        n = stats[-1]
        mean = stats[:c] / n
        var = (stats[c : 2 * c] / n - mean * mean).clamp(min=0.0)
        tracked = self.num_batches_tracked
        if self.track_running_stats and self.running_mean is not None and self.running_var is not None:
            assert tracked is not None  # kept with the running statistics
            with torch.no_grad():
                tracked += 1
                m = self.momentum if self.momentum is not None else 1.0 / float(tracked)
                self.running_mean.mul_(1 - m).add_(m * mean.detach())
                self.running_var.mul_(1 - m).add_(m * var.detach() * n / (n - 1).clamp(min=1.0))
        y = (x - mean.view(1, c, 1, 1)) * torch.rsqrt(var.view(1, c, 1, 1) + self.eps)
        if self.affine:
            y = y * self.weight.view(1, c, 1, 1) + self.bias.view(1, c, 1, 1)
        return y


def convert_cpu_syncbn(module: nn.Module) -> nn.Module:
    """Replace every BatchNorm2d by AllReduceBatchNorm2d, keeping parameters and buffers."""
    for name, child in module.named_children():
        if isinstance(child, nn.BatchNorm2d) and not isinstance(child, AllReduceBatchNorm2d):
            new = AllReduceBatchNorm2d(
                child.num_features, child.eps, child.momentum, child.affine, child.track_running_stats
            )
            new.load_state_dict(child.state_dict())
            new.to(next(child.buffers()).device if list(child.buffers()) else "cpu")
            setattr(module, name, new)
        else:
            convert_cpu_syncbn(child)
    return module


def wrap_model(model: nn.Module, env: DistEnv) -> nn.Module:
    """Move to the device; under DDP also make BatchNorm synchronous and wrap in DDP."""
    model = model.to(env.device)
    if not env.distributed:
        return model
    if env.device.type == "cuda":
        model = nn.SyncBatchNorm.convert_sync_batchnorm(model)
        return nn.parallel.DistributedDataParallel(model, device_ids=[env.device.index])
    model = convert_cpu_syncbn(model)
    return nn.parallel.DistributedDataParallel(model)


def mean_over_processes(values: dict[str, float], env: DistEnv) -> dict[str, float]:
    """Average scalar logs over processes (equal local batches: the global-batch mean)."""
    if not env.distributed:
        return values
    keys = sorted(values)
    t = torch.tensor([values[k] for k in keys], dtype=torch.float64, device=env.device)
    dist.all_reduce(t)
    return {k: float(v) / env.world for k, v in zip(keys, t.tolist())}


def gather_objects(obj: Any, env: DistEnv) -> list[Any]:
    """Every process's `obj` (in rank order); [obj] when not distributed."""
    if not env.distributed:
        return [obj]
    out: list[Any] = [None] * env.world
    dist.all_gather_object(out, obj)
    return out


def barrier(env: DistEnv) -> None:
    """Synchronise processes (no-op for one process)."""
    if env.distributed:
        dist.barrier()
