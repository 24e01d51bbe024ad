"""DistributedDataParallel set-up when launched under torchrun (WORLD_SIZE > 1): gloo on CPU, nccl on CUDA."""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import torch


@dataclass(frozen=True)
class DistInfo:
    rank: int = 0
    world: int = 1
    local_rank: int = 0

    @property
    def enabled(self) -> bool:
        return self.world > 1

    @property
    def main(self) -> bool:
        return self.rank == 0


def world_from_env() -> DistInfo:
    """The torchrun environment (RANK, WORLD_SIZE, LOCAL_RANK), or a single process."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1:
        return DistInfo()
    return DistInfo(int(os.environ.get("RANK", "0")), world, int(os.environ.get("LOCAL_RANK", "0")))


def resolve_device(device: str, dist: DistInfo | None = None) -> torch.device:
    """'auto' -> CUDA when present, else CPU; under torchrun each process takes cuda:LOCAL_RANK."""
    from ..errors import ConfigError

    dist = dist or DistInfo()
    if device == "auto":
        device = "cuda" if torch.cuda.is_available() else "cpu"
    try:
        dev = torch.device(device)
    except RuntimeError:
        raise ConfigError(f"--device {device!r} is not a torch device (auto, cpu, cuda, cuda:N)") from None
    if dev.type == "cuda":
        if not torch.cuda.is_available():
            raise ConfigError("--device cuda asked for, but this torch has no CUDA device")
        if dist.enabled and dev.index is None:
            dev = torch.device("cuda", dist.local_rank)
    return dev


def init_process_group(dist: DistInfo, device: torch.device) -> None:
    if not dist.enabled or torch.distributed.is_initialized():
        return
    backend = "nccl" if device.type == "cuda" else "gloo"
    if device.type == "cuda":
        torch.cuda.set_device(device)
    torch.distributed.init_process_group(backend=backend, rank=dist.rank, world_size=dist.world)


def barrier(dist: DistInfo) -> None:
    if dist.enabled and torch.distributed.is_initialized():
        torch.distributed.barrier()


def all_reduce_sum(value: float, dist: DistInfo, device: torch.device) -> float:
    if not dist.enabled:
        return value
    t = torch.tensor([value], dtype=torch.float64, device=device)
    torch.distributed.all_reduce(t)
    return float(t.item())


def destroy(dist: DistInfo) -> None:
    if dist.enabled and torch.distributed.is_initialized():
        torch.distributed.destroy_process_group()


@contextmanager
def distributed_session(device: str) -> Iterator[tuple[DistInfo, torch.device]]:
    """This process's place in a torchrun launch (a single process outside one) and its device, with the process
    group up for the block's duration and torn down however the block ends."""
    dist = world_from_env()
    dev = resolve_device(device, dist)
    init_process_group(dist, dev)
    try:
        yield dist, dev
    finally:
        destroy(dist)
