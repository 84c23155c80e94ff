"""Typed configs: dataclasses filled from a TOML file, then ``--set key=value`` overrides.

Unknown keys and values of the wrong type are refused with the file (or ``--set``) and the
field named, so a typo in a sweep file fails before hours of training.
"""

from __future__ import annotations

import dataclasses
import tomllib
import typing
from pathlib import Path
from typing import Any, TypeVar

T = TypeVar("T")


class ConfigError(ValueError):
    pass


def json_object(text: str, flag: str, expected: str) -> dict:
    """A command-line option given as a JSON object (``--tracker '{"mu": 0.7}'``); a
    ValueError naming ``flag`` and the text when it is not JSON, or ``expected`` when it is
    JSON but not an object."""
    import json

    try:
        value = json.loads(text)
    except json.JSONDecodeError as err:
        raise ValueError(f"{flag} {text!r}: not JSON ({err})") from None
    if not isinstance(value, dict):
        raise ValueError(f"{flag} {text!r}: {expected}")
    return value


def _coerce(cls: type, kind: Any, name: str, value: Any, where: str) -> Any:
    args = typing.get_args(kind)
    if type(None) in args and len(args) == 2:  # ``X | None``: TOML has no null, so check as X
        kind = next(a for a in args if a is not type(None))
    if kind is bool:
        if isinstance(value, bool):
            return value
    elif kind is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
    elif kind is float:
        if isinstance(value, int | float) and not isinstance(value, bool):
            return float(value)
    elif kind is str:
        if isinstance(value, str):
            return value
    else:  # other annotations (tuples, unions): accept as given
        return value
    raise ConfigError(f"{where}: {cls.__name__}.{name} expects {kind.__name__}, got {value!r}")


def read_toml(path: str | Path) -> dict:
    path = Path(path)
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"{path}: config file not found") from None
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{path}: invalid TOML ({err})") from None


def build(cls: type[T], values: dict, where: str) -> T:
    """``cls(**values)`` with unknown keys and wrong types reported against ``where``."""
    fields = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(values) - fields)
    if unknown:
        raise ConfigError(f"{where}: unknown {cls.__name__} field(s) {unknown}; known: {sorted(fields)}")
    hints = typing.get_type_hints(cls)
    kwargs = {k: _coerce(cls, hints.get(k), k, v, where) for k, v in values.items()}
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as err:
        raise ConfigError(f"{where}: {err}") from None


def load(cls: type[T], path: str | Path | None = None, overrides: dict | None = None) -> T:
    """Defaults <- TOML file <- overrides."""
    values: dict = {}
    where = "defaults"
    if path is not None:
        values.update(read_toml(path))
        where = str(path)
    if overrides:
        values.update(overrides)
        where = f"{where} + --set {sorted(overrides)}"
    return build(cls, values, where)
