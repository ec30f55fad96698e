"""torchrun support: gloo on CPU, nccl on GPU. Pretraining is data-parallel (one scene per process per
step); evaluation splits the scenes over the ranks and gathers the results on rank 0.

torch is imported only where several processes run, so that a single process deciding to skip its stage
never imports it; a device may be a torch device or its name ("cpu")."""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import TYPE_CHECKING

from .precision import device_type

if TYPE_CHECKING:
    import torch


@dataclass(frozen=True)
class DistInfo:
    rank: int = 0
    world_size: int = 1
    local_rank: int = 0

    @property
    def enabled(self) -> bool:
        return self.world_size > 1

    @property
    def is_main(self) -> bool:
        return self.rank == 0


def init_distributed(device: torch.device) -> DistInfo:
    """Join the process group torchrun describes in the environment (no-op for a single process)."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1:
        return DistInfo()
    info = DistInfo(int(os.environ["RANK"]), world, int(os.environ.get("LOCAL_RANK", "0")))
    import torch.distributed as dist

    if not dist.is_initialized():
        dist.init_process_group(backend="nccl" if device_type(device) == "cuda" else "gloo")
    return info


def local_device(device: torch.device, info: DistInfo) -> torch.device:
    """Each process on a GPU machine takes the GPU of its local rank."""
    if device_type(device) == "cuda" and info.enabled:
        import torch

        torch.cuda.set_device(info.local_rank)
        return torch.device("cuda", info.local_rank)
    return device


def wrap(module: torch.nn.Module, info: DistInfo, device: torch.device) -> torch.nn.Module:
    if not info.enabled:
        return module
    import torch
    from torch.nn.parallel import DistributedDataParallel

    device = torch.device(device)
    ids = [device.index] if device.type == "cuda" else None
    return DistributedDataParallel(module, device_ids=ids)


def mean_over_ranks(value: torch.Tensor, info: DistInfo) -> torch.Tensor:
    """All-reduce mean (a copy); every rank gets the same number, so every rank takes the same decision."""
    if not info.enabled:
        return value
    import torch.distributed as dist

    out = value.detach().clone()
    dist.all_reduce(out, op=dist.ReduceOp.SUM)
    return out / info.world_size


def barrier(info: DistInfo) -> None:
    if info.enabled:
        import torch.distributed as dist

        dist.barrier()


def shutdown(info: DistInfo) -> None:
    if not info.enabled:
        return
    import torch.distributed as dist

    if dist.is_initialized():
        dist.destroy_process_group()


def broadcast_object(obj, info: DistInfo):
    """Rank 0's ``obj`` on every rank (picklable; used for small decisions such as skip/fresh)."""
    if not info.enabled:
        return obj
    import torch.distributed as dist

    box = [obj if info.is_main else None]
    dist.broadcast_object_list(box, src=0)
    return box[0]


def gather_objects(obj, info: DistInfo) -> list:
    """[rank 0's obj, rank 1's obj, ...] on rank 0 (and [] elsewhere); [obj] for a single process."""
    if not info.enabled:
        return [obj]
    import torch.distributed as dist

    parts = [None] * info.world_size if info.is_main else None
    dist.gather_object(obj, parts, dst=0)
    return parts if info.is_main else []
