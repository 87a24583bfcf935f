"""Where training runs: the device (`--device auto|cpu|cuda`), bf16 autocast on GPU, and the process
group of a `torchrun` launch.

    with training_world("auto") as world:          # one process, or torchrun's RANK / WORLD_SIZE
        device = world.device                       # cuda:LOCAL_RANK under torchrun on GPUs, else cpu
        mine = world.share(global_batch)            # this process's part of a global batch

Data parallel training here keeps the global batch of a single process: every process draws the
same batches in the same order (same seed) and takes every WORLD_SIZE-th clip of each, and the loss
of a part is its share of the global batch's loss (summed, divided by the global token count), so
after DistributedDataParallel averages the gradients each step equals the single-process step.
"""
from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from datetime import timedelta
from typing import TypeVar

from rsk.errors import UsageError

DEVICES = ("auto", "cpu", "cuda")
T = TypeVar("T")


def select_device(name: str = "auto", local_rank: int = 0, cuda_available: bool | None = None):
    """torch.device for `--device`: auto = the process's GPU when CUDA is available, else the CPU;
    cuda (or cuda:N) fails with a UsageError where no GPU is visible."""
    import torch

    if cuda_available is None:
        cuda_available = torch.cuda.is_available()
    base = name.split(":", 1)[0]
    if base not in DEVICES or (":" in name and base != "cuda"):
        raise UsageError(f"--device {name}: choose auto, cpu or cuda (or cuda:N)")
    if base == "cpu" or (base == "auto" and not cuda_available):
        return torch.device("cpu")
    if not cuda_available:
        raise UsageError(f"--device {name}: no CUDA GPU is visible to torch (torch.cuda.is_available() is False); "
                         "use --device cpu or auto")
    if ":" in name:
        return torch.device(name)
    return torch.device("cuda", local_rank)


def autocast(device):
    """Mixed precision where it pays: bf16 autocast on a GPU that has bf16, off on the CPU (where
    bf16 LSTMs are slower than fp32 and gain nothing). Loss and softmax stay fp32 under autocast."""
    import torch

    enabled = device.type == "cuda" and torch.cuda.is_bf16_supported()
    return torch.autocast(device_type=device.type, dtype=torch.bfloat16, enabled=enabled)


@dataclass
class World:
    """This process's place among the processes training one model."""

    rank: int = 0
    size: int = 1
    local_rank: int = 0
    device: object = None  # torch.device

    @property
    def primary(self) -> bool:
        """Rank 0 writes checkpoints, logs and progress."""
        return self.rank == 0

    def share(self, items: Sequence[T]) -> list[int]:
        """Positions in `items` (a global batch) this process trains on: every size-th, from rank."""
        return list(range(self.rank, len(items), self.size))

    def barrier(self) -> None:
        if self.size > 1:
            import torch.distributed as dist

            dist.barrier()

    def sum(self, values: Sequence[float]) -> list[float]:
        """Element-wise sum of `values` over the processes (float64), the values themselves alone."""
        if self.size == 1:
            return [float(v) for v in values]
        import torch
        import torch.distributed as dist

        t = torch.tensor([float(v) for v in values], dtype=torch.float64,
                         device=self.device if getattr(self.device, "type", "cpu") == "cuda" else "cpu")
        dist.all_reduce(t)
        return t.cpu().tolist()


def world_from_env() -> tuple[int, int, int]:
    """(rank, world size, local rank) as torchrun sets them; (0, 1, 0) for a plain process."""
    return (int(os.environ.get("RANK", 0)), int(os.environ.get("WORLD_SIZE", 1)), int(os.environ.get("LOCAL_RANK", 0)))


@contextlib.contextmanager
def training_world(device: str = "auto", timeout_minutes: float = 60.0) -> Iterator[World]:
    """The World of this process; under torchrun (WORLD_SIZE > 1) a process group for the time of the
    block: NCCL between GPUs, gloo between CPU processes."""
    rank, size, local_rank = world_from_env()
    dev = select_device(device, local_rank)
    world = World(rank, size, local_rank, dev)
    if size == 1:
        yield world
        return
    import torch
    import torch.distributed as dist

    if dev.type == "cuda":
        torch.cuda.set_device(dev)
    started = not dist.is_initialized()
    if started:
        dist.init_process_group("nccl" if dev.type == "cuda" else "gloo", timeout=timedelta(minutes=timeout_minutes))
    try:
        yield world
    finally:
        if started:
            dist.destroy_process_group()
