"""Data-parallel training across processes (torch DistributedDataParallel's scheme, without
its module wrapper): started by ``torchrun``, whose environment (WORLD_SIZE, RANK,
LOCAL_RANK, MASTER_ADDR, MASTER_PORT) it detects. Every process builds the same model from
the same seed, draws its own batches, and averages each parameter's gradient over the
processes as soon as it is accumulated (so clipping and the optimiser see the average); only
rank 0 writes checkpoints, logs and progress. ``batch`` in a config is per process, so N
processes train with an effective batch of N x batch. Backend: gloo on CPU, nccl on CUDA (``--device cuda``: each
process takes the GPU of its LOCAL_RANK)."""

from __future__ import annotations

import os

import torch
import torch.distributed as dist


def world() -> tuple[int, int]:
    """(rank, world size) of this process; (0, 1) outside ``torchrun``."""
    n = int(os.environ.get("WORLD_SIZE", "1"))
    return (int(os.environ.get("RANK", "0")), n) if n > 1 else (0, 1)


def init() -> tuple[int, int]:
    """Join the process group once (a no-op outside ``torchrun``); returns (rank, world)."""
    rank, n = world()
    if n > 1 and not dist.is_initialized():
        from harness.device import current

        dist.init_process_group("nccl" if current().type == "cuda" else "gloo")
    return rank, n


def average_gradients(modules) -> list:
    """Average every trainable parameter's gradient over the processes as it is accumulated;
    returns the hook handles (nothing outside ``torchrun``)."""
    _, n = world()
    if n == 1:
        return []

    def hook(p: torch.Tensor) -> None:
        dist.all_reduce(p.grad, op=dist.ReduceOp.SUM)
        p.grad.div_(n)

    return [
        p.register_post_accumulate_grad_hook(hook) for m in modules for p in m.parameters() if p.requires_grad
    ]


def barrier() -> None:
    if dist.is_initialized():
        dist.barrier()
