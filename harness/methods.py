"""The method plugin interface and its registry (the ``harness.methods`` entry-point group).

A method maps (text, state history) to actions and nothing else: the harness owns the env,
the rollout loop and the metrics. A plugin is a class with

* ``name``: its registry name; ``config_class``: its typed config dataclass (one TOML file
  per size in ``configs/<name>/``);
* ``sampling_options``: the inference settings ``load`` takes (``SamplingOption``: name,
  type, help; None as a value means "the checkpoint config's"); the CLI builds
  ``harness run --method NAME``'s flags from them, so ``--help`` lists the method's own;
* ``train(data, cfg, out, progress=True, provenance=None, stop_after=None) -> Path | None``:
  behaviour cloning on a ``PhysDataset`` (on the shared workspace,
  ``methods.common.workspace``); writes checkpoints under ``out`` (resumable) and returns
  the final one (None when ``stop_after`` iterations ended this invocation early);
* ``load(checkpoint, **sampling) -> Policy``: a batched closed-loop policy.

A ``Policy`` has ``history`` (states it wants, h) and ``chunk`` (actions it returns per
call), ``checkpoint`` (the metadata of what it loaded: at least ``config`` and
``data_hash``), ``options`` (every sampling option in force, defaults filled in), and two
methods: ``begin(texts, initial_states, seed)`` once per batch of episodes, then
``act(state_history) -> actions`` with state_history (B, h, 358) raw states, oldest first,
and actions (B, chunk, 69) PD targets in radians. A policy with a clock (MIND's
``elapsed_time``) also has ``frame`` (B,) int: the index in its episode of the newest state
of the next ``act``'s history. It counts it itself from ``begin``, as the rollout loop runs
every returned action; tools that ask from other frames (teacher forcing, DAgger) set it.
A policy with ``needs_sim_state = True`` (one that drives the tracking expert) gets
``act(state_history, qpos, qvel)``: the simulator's positions (B, 76) and velocities
(B, 75) too. A policy that can change its caption mid-episode has ``can_change_text = True``
and ``change_text(texts, which)`` (``harness generate``).

Optional capabilities are declared in ``Policy`` with their defaults in ``OPTIONAL`` and read
with ``capable(policy, name)``. The commands reach this registry through ``harness.resolve``.
A new method, here or in a package of its own, builds on ``methods.common`` (plugin base,
config base, the training workspace) and adds one line to an entry-point group: see
docs/add-a-method.md.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from functools import cache, lru_cache
from importlib.metadata import entry_points
from pathlib import Path
from typing import Protocol

import numpy as np

GROUP = "harness.methods"


@lru_cache(maxsize=1)
def builtin_methods() -> dict[str, str]:
    """The methods of this source tree: the ``harness.methods`` entry points its
    pyproject.toml declares (the one list), for a checkout that was never pip-installed."""
    path = Path(__file__).resolve().parents[1] / "pyproject.toml"
    if not path.is_file():  # an installed copy without its source tree: the entry points say
        return {}
    return dict(tomllib.loads(path.read_text())["project"]["entry-points"].get(GROUP, {}))


@dataclass(frozen=True)
class SamplingOption:
    """One inference setting a method's ``load`` takes; the CLI flag is ``--name-with-dashes``."""

    name: str
    type: type  # int, float or str
    help: str
    metavar: str = "X"
    minimum: float | None = None  # refused below this (by the CLI, naming the flag)
    #: the method's paper leaves it open: ``harness tune`` chooses it on val, by one rule for
    #: every method (configs/tuning/); the others are fixed by the paper or are diagnostics
    open: bool = False

    @property
    def flag(self) -> str:
        return "--" + self.name.replace("_", "-")


class Policy(Protocol):
    history: int
    chunk: int
    checkpoint: dict
    options: dict

    def begin(self, texts: list[str], initial_states: np.ndarray, seed: int) -> None:
        """Start B episodes: captions (B,), initial states (B, 358), a seed for sampling."""

    def act(self, state_history: np.ndarray) -> np.ndarray:
        """(B, history, 358) raw states, oldest first -> (B, chunk, 69) PD targets."""

    # optional capabilities: a policy that lacks one has the default of ``OPTIONAL``, read
    # through ``capable(policy, name)``
    needs_sim_state: bool  # act(state_history, qpos, qvel): it drives the tracking expert
    can_change_text: bool  # change_text(texts, which): captions switched mid-episode
    needs_items: bool  # begin_items(items) before begin: the episodes' own items (clip ids)


#: the optional capabilities of a ``Policy`` and their defaults
OPTIONAL = {"needs_sim_state": False, "can_change_text": False, "needs_items": False}


def capable(policy, name: str) -> bool:
    """Whether ``policy`` has optional capability ``name`` (``OPTIONAL``'s default if it says nothing)."""
    return bool(getattr(policy, name, OPTIONAL[name]))


class Method(Protocol):
    name: str
    label: str  # what summaries and tables call it, e.g. "CLoSD (ID tracker)"; optional (the name)
    config_class: type
    sampling_options: tuple[SamplingOption, ...]

    @classmethod
    def train(
        cls,
        data,
        cfg,
        out: Path,
        progress: bool = True,
        provenance: dict | None = None,
        stop_after: int | None = None,
    ) -> Path | None: ...

    @classmethod
    def load(cls, checkpoint: Path, **sampling) -> Policy: ...


def available_methods() -> dict[str, str]:
    """Registry name -> 'module:attr'."""
    found = dict(builtin_methods())
    found.update({ep.name: ep.value for ep in entry_points(group=GROUP)})
    return found


def trained_method(name: str) -> str:
    """The method whose training ``name`` rolls out: its own, or the one it names as
    ``checkpoint_method`` (plan_track rolls out the CLoSD planner)."""
    return getattr(load_method(name), "checkpoint_method", None) or name


def needs_checkpoint(name: str) -> bool:
    """Whether method ``name`` loads a trained checkpoint; a reference row (stand still, the
    expert) declares ``needs_checkpoint = False`` and is rolled out without one or a training."""
    return bool(getattr(load_method(name), "needs_checkpoint", True))


def method_label(name: str) -> str:
    """What summaries and tables call method ``name``: its ``label``, or its name."""
    return getattr(load_method(name), "label", name)


def method_help() -> str:
    """``--method`` help: the registered names."""
    return f"one of: {', '.join(sorted(available_methods()))} (default mind)"


@cache
def load_method(name: str) -> type[Method]:
    """The plugin class registered as ``name``, imported once per process (every command
    and helper that asks again gets the same class)."""
    import importlib

    methods = available_methods()
    if name not in methods:
        raise ValueError(f"unknown method {name!r}; known: {', '.join(sorted(methods))}")
    module, attr = methods[name].split(":")
    return getattr(importlib.import_module(module), attr)
