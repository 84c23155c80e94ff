"""The base of a method plugin: what every method's plugin class would otherwise write again.

A plugin (``harness.methods``' ``Method`` contract) built on ``MethodPlugin`` states

* ``name``, ``label``, ``config_class``, ``sampling_options`` (as the contract says);
* ``trainer``: ``"module:function"``, the method's ``train(data, cfg, out, progress,
  provenance, stop_after)`` on the shared workspace (imported only when training);
* ``build(ckpt, cfg, **sampling) -> Policy``: the policy from a checkpoint that
  ``MethodPlugin.load`` has read safely (``methods.common.checkpoint.read_final``) and
  whose config it has rebuilt; ``load`` attaches the checkpoint as ``policy.checkpoint``.

An error ``build`` raises about the checkpoint (a ``ValueError``) comes back naming its file.
A row with no training and no checkpoint builds on ``ReferenceRow`` and defines ``make``.
"""

from __future__ import annotations

import importlib
from pathlib import Path
from typing import ClassVar

from methods.common.checkpoint import CheckpointError, read_final


class MethodPlugin:
    name: ClassVar[str]
    label: ClassVar[str]
    config_class: ClassVar[type]
    sampling_options: ClassVar[tuple] = ()
    trainer: ClassVar[str]
    #: whose checkpoints ``load`` reads (None: this method's own)
    checkpoint_method: ClassVar[str | None] = None

    @classmethod
    def train(cls, data, cfg, out: Path, progress: bool = True, provenance: dict | None = None,
              stop_after: int | None = None) -> Path | None:  # fmt: skip
        module, attr = cls.trainer.split(":")
        return getattr(importlib.import_module(module), attr)(
            data, cfg, out, progress, provenance, stop_after
        )

    @classmethod
    def read(cls, checkpoint: str | Path) -> dict:
        """The final checkpoint at ``checkpoint``, read safely (a ``CheckpointError`` if it is
        none, another method's or unfinished)."""
        return read_final(checkpoint, cls.checkpoint_method or cls.name)

    @classmethod
    def load(cls, checkpoint: str | Path, **sampling):
        ckpt = cls.read(checkpoint)
        cfg = cls.config_class(**ckpt["config"])
        try:
            policy = cls.build(ckpt, cfg, **sampling)
        except CheckpointError as err:
            raise CheckpointError(f"{checkpoint}: {err}") from None
        except ValueError as err:
            raise ValueError(f"{checkpoint}: {err}") from None
        policy.checkpoint = ckpt
        return policy

    @classmethod
    def build(cls, ckpt: dict, cfg, **sampling):
        raise TypeError(f"plugin {cls.__name__} defines no build(ckpt, cfg, **sampling) and no load")


class ReferenceRow(MethodPlugin):
    """A row with no training and no checkpoint (stand still, the expert): ``harness run``
    loads it with ``load(None, **sampling)``, which calls ``make(**sampling)``; ``train`` says
    why it needs none (``no_training``)."""

    needs_checkpoint: ClassVar[bool] = False
    no_training: ClassVar[str]

    @classmethod
    def train(cls, data, cfg, out: Path, progress: bool = True, provenance: dict | None = None,
              stop_after: int | None = None) -> Path | None:  # fmt: skip
        raise ValueError(
            f"method {cls.name} needs no training: {cls.no_training} (harness run --method {cls.name})"
        )

    @classmethod
    def load(cls, checkpoint: str | Path | None = None, **sampling):
        if checkpoint is not None:
            raise ValueError(f"method {cls.name} takes no checkpoint, got {checkpoint}")
        return cls.make(**sampling)

    @classmethod
    def make(cls, **sampling):
        raise TypeError(f"reference row {cls.__name__} defines no make(**sampling)")
