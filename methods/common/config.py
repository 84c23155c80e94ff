"""The checks every method config runs in ``__post_init__``, with one wording of their errors."""

from __future__ import annotations

from collections.abc import Callable


def checker(method: str) -> Callable[[bool, str], None]:
    """``need(cond, msg)``: a ValueError ``"<method> config: <msg>"`` unless ``cond``."""

    def need(cond: bool, msg: str) -> None:
        if not cond:
            raise ValueError(f"{method} config: {msg}")

    return need


def need_positive(cfg, need: Callable[[bool, str], None], names: str) -> None:
    """Each of the fields ``names`` (space-separated) of ``cfg`` at least 1."""
    for name in names.split():
        need(int(getattr(cfg, name)) >= 1, f"{name} = {getattr(cfg, name)}, expected >= 1")
