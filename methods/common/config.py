"""The base of every learned method's config: the training fields the shared workspace reads,
their checks, ``to_dict``, and one wording of every config error.

A method's config is a dataclass subclass of ``TrainingConfig``; it redeclares a shared field
where its own default differs (keeping the field's place), names the fields of its own that
must be at least 1 in ``positive``, and adds its other checks in ``check(need)``. Config
hashes are of ``to_dict()`` with sorted keys, so where a field is declared changes none.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import ClassVar

Need = Callable[[bool, str], None]


def checker(method: str) -> Need:
    """``need(cond, msg)``: a ValueError ``"<method> config: <msg>"`` unless ``cond``."""

    def need(cond: bool, msg: str) -> None:
        if not cond:
            raise ValueError(f"{method} config: {msg}")

    return need


def need_positive(cfg, need: Need, names: str) -> None:
    """Each of the fields ``names`` (space-separated) of ``cfg`` at least 1."""
    for name in names.split():
        need(int(getattr(cfg, name)) >= 1, f"{name} = {getattr(cfg, name)}, expected >= 1")


@dataclass
class TrainingConfig:
    text_encoder: str = "minilm"  # harness.text.load_backbone's name
    guidance: float = 1.0  # classifier-free guidance scale at sampling (1: conditional only)
    batch: int = 64
    iters: int = 1000
    lr: float = 1e-4
    weight_decay: float = 0.0
    warmup: int = 0  # learning-rate warm-up iterations
    checkpoint_every: int = 1000  # iterations between resume points
    seed: int = 0

    #: the method's registry name, for error messages
    method: ClassVar[str] = "method"
    #: the subclass's own fields (space-separated) that must be at least 1
    positive: ClassVar[str] = ""

    def __post_init__(self) -> None:
        need = checker(self.method)
        need_positive(self, need, f"batch iters checkpoint_every {self.positive}")
        need(self.guidance >= 0, f"guidance {self.guidance} must be >= 0")
        need(self.warmup >= 0, f"warmup {self.warmup} must be >= 0")
        self.check(need)

    def check(self, need: Need) -> None:
        """The method's own checks (``need(cond, msg)`` for each); none by default."""

    def to_dict(self) -> dict:
        return asdict(self)
