"""Where the tensors of a training, a rollout or an evaluation live: ``--device cpu | cuda |
cuda:N | auto``.

A command resolves its ``--device`` once (``resolve``) and runs its work inside ``on(device)``.
On the CPU that changes nothing: no mode is entered and every tensor is made where it always
was, so CPU results are bit for bit those of a build without devices. On a CUDA device
``on`` makes it torch's default device, so modules and the tensors the models make for
themselves (noise, timesteps, masks) are born there; the few places where data crosses from
numpy (batches, states) move it with ``here`` and read results back with ``.cpu()``, and
random generators are made with ``generator()``. Under ``torchrun`` a CUDA process takes the
GPU of its ``LOCAL_RANK``.

Mixed precision (``--amp``, training on CUDA only): ``autocast()`` runs the forward passes in
bfloat16 (no loss scaling needed); parameters, optimiser state and checkpoints stay float32.
"""

from __future__ import annotations

import os
from contextlib import contextmanager, nullcontext

import torch

DEVICES = "cpu | cuda | cuda:N | auto"


def resolve(name: str | None = "cpu") -> torch.device:
    """``cpu``, ``cuda`` (this process's GPU: ``LOCAL_RANK`` under torchrun, else 0),
    ``cuda:N``, or ``auto`` (CUDA when torch sees a GPU, else the CPU)."""
    name = (name or "cpu").strip().lower()
    if name == "auto":
        name = "cuda" if torch.cuda.is_available() else "cpu"
    if name == "cpu":
        return torch.device("cpu")
    if name == "cuda" or name.startswith("cuda:"):
        if not torch.cuda.is_available():
            raise ValueError(
                f"--device {name}: torch {torch.__version__} sees no CUDA device "
                "(a CPU-only wheel, or no GPU here); use --device cpu or auto"
            )
        index = int(os.environ.get("LOCAL_RANK", "0")) if name == "cuda" else int(name.split(":", 1)[1])
        if not 0 <= index < torch.cuda.device_count():
            raise ValueError(
                f"--device {name}: GPU {index} does not exist ({torch.cuda.device_count()} visible)"
            )
        return torch.device("cuda", index)
    raise ValueError(f"--device {name!r}: one of {DEVICES}")


def current() -> torch.device:
    """The device the work in progress runs on (the CPU outside ``on``)."""
    return torch.get_default_device()


_AMP = [False]  # mixed precision asked for by the innermost ``on``


@contextmanager
def on(device: torch.device, amp: bool = False):
    """Run the block with ``device`` as torch's default device (nothing changes on the CPU);
    ``amp``: the block's ``autocast()`` runs in bfloat16 (CUDA only)."""
    if amp and device.type != "cuda":
        raise ValueError("--amp (mixed precision) needs a CUDA --device")
    before_amp = _AMP[0]
    _AMP[0] = bool(amp)
    if device.type == "cpu":
        try:
            yield device
        finally:
            _AMP[0] = before_amp
        return
    before = torch.get_default_device()
    torch.cuda.set_device(device)
    torch.set_default_device(device)
    try:
        yield device
    finally:
        torch.set_default_device(before)
        _AMP[0] = before_amp


def here(tree):
    """Tensors of ``tree`` (a tensor, or a dict / list / tuple of them and other values)
    moved to the current device; the same objects on the CPU."""
    dev = current()
    if dev.type == "cpu":
        return tree
    if isinstance(tree, torch.Tensor):
        return tree.to(dev, non_blocking=True)
    if isinstance(tree, dict):
        return {k: here(v) for k, v in tree.items()}
    if isinstance(tree, list | tuple):
        return type(tree)(here(v) for v in tree)
    return tree


def generator(seed: int | None = None) -> torch.Generator:
    """A random generator on the current device (seeded when ``seed`` is given)."""
    g = torch.Generator(device=current())
    return g.manual_seed(int(seed)) if seed is not None else g


def autocast():
    """A training forward pass's context: bfloat16 autocast when the enclosing ``on`` asked
    for ``amp``, else nothing."""
    if not _AMP[0]:
        return nullcontext()
    return torch.autocast("cuda", dtype=torch.bfloat16)
