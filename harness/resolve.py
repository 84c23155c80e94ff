"""The one seam between the commands and the methods.

Every command that trains, rolls out or reads a method (``harness train``, ``run``,
``generate``, the interactive session, the sweeps and the pipeline) finds here: a method's
config files (``configs/<method>/<name>.toml``), its default checkpoint and the default
evaluator (``runs/`` first, else what ``checkpoints/`` ships), its sampling options as CLI
flags and their checks, and ``resolve_policy``: the method class, resolved once, and its
loaded policy. Nothing here knows a particular method; they come through the registry
(``harness.methods``).
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

from harness.methods import load_method, method_label, needs_checkpoint, trained_method

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"
#: small checkpoints produced by the project's own commands (see checkpoints/README.md)
SHIPPED = ROOT / "checkpoints"


def config_dir(method: str) -> Path:
    """Where ``method``'s named configs live: configs/<method>/ of this tree, else the folder
    its plugin names as ``config_dir`` (a method from a package of its own)."""
    folder = CONFIGS / method
    if not folder.is_dir():
        try:
            own = getattr(load_method(method), "config_dir", None)
        except ValueError:  # an unknown method: the command says so
            own = None
        folder = Path(own) if own else folder
    return folder


def config_path(method: str, config: str) -> Path:
    """``cpu`` / ``paper`` (or any name) -> <config_dir>/<name>.toml; else a file path."""
    return named_config(method, config_dir(method), config)


def named_config(owner: str, folder: Path, config: str) -> Path:
    """``config``: a name -> ``folder/<name>.toml`` (an error naming ``owner`` and the known
    names when there is none), or a file path as given."""
    if config.endswith(".toml") or "/" in config:
        return Path(config)
    path = Path(folder) / f"{config}.toml"
    if not path.is_file():
        known = sorted(p.stem for p in path.parent.glob("*.toml"))
        raise ValueError(
            f"no config {config!r} for {owner}: {path} does not exist; known: {', '.join(known) or 'none'}"
        )
    return path


def _first_existing(*paths: Path) -> Path | None:
    return next((p for p in paths if p.exists()), None)


def default_evaluator() -> Path | None:
    """runs/evaluator/evaluator.pt, else the shipped one."""
    return _first_existing(Path("runs/evaluator/evaluator.pt"), SHIPPED / "evaluator" / "evaluator.pt")


def default_checkpoint(method: str, config: str = "cpu") -> Path | None:
    """runs/<method>/<config>/model.pt, else the shipped one; a method that runs another's
    checkpoint (plan_track: the CLoSD planner's) names it as ``checkpoint_method``."""
    try:
        method = trained_method(method)
    except ValueError:
        pass
    return _first_existing(Path(f"runs/{method}/{config}/model.pt"), SHIPPED / method / config / "model.pt")


def method_options(method: str) -> tuple:
    """The sampling options ``method`` declares (none for an unknown method: the command
    then says it is unknown)."""
    try:
        return tuple(load_method(method).sampling_options)
    except ValueError:
        return ()


def method_from_argv(argv: list[str] | None) -> str:
    """The ``--method`` of a command line (default mind), before it is parsed: a command's
    flags include the chosen method's own sampling options."""
    argv = list(argv or [])
    for i, a in enumerate(argv):
        if a == "--method" and i + 1 < len(argv):
            return argv[i + 1]
        if a.startswith("--method="):
            return a.split("=", 1)[1]
    return "mind"


def add_sampling_flags(parser: argparse.ArgumentParser, argv: list[str] | None) -> None:
    """The sampling options of the command line's ``--method`` as a group of flags."""
    method = method_from_argv(argv)
    group = parser.add_argument_group(
        f"sampling options of method {method} (harness {parser.prog.split()[-1]} --method NAME --help: another's)"
    )
    for o in method_options(method):
        group.add_argument(o.flag, type=o.type, metavar=o.metavar, help=o.help)


def sampling_given(args: argparse.Namespace) -> dict:
    """The sampling options of ``args.method`` that the command line gave."""
    return {
        o.name: getattr(args, o.name)
        for o in method_options(args.method)
        if getattr(args, o.name, None) is not None
    }


def check_sampling(cls, sampling: dict) -> None:
    """Sampling options given to method ``cls``: its own, within their bounds."""
    declared = {o.name: o for o in cls.sampling_options}
    unknown = sorted(set(sampling) - set(declared))
    if unknown:
        raise ValueError(
            f"method {cls.name} has no {', '.join(unknown)} setting; its own: {', '.join(declared) or 'none'}"
        )
    for name, value in sampling.items():
        o = declared[name]
        if o.minimum is not None and value < o.minimum:
            raise ValueError(f"{o.flag} {value}: must be >= {o.minimum:g}")


def read_checkpoint(method: str, path: str | Path) -> dict | None:
    """The final checkpoint of ``method`` at ``path`` (its config, data hash, weights), or None
    where there is none of that method's (the plugin's ``read``)."""
    try:
        return load_method(method).read(path)
    except ValueError:  # CheckpointError is one
        return None


@dataclass
class Resolved:
    """A method resolved for one command: its plugin class, the checkpoint (None for a method
    that loads none) and the loaded policy."""

    cls: type
    checkpoint: Path | None
    policy: object

    @property
    def label(self) -> str:
        return method_label(self.cls.name)


def resolve_policy(method: str, ckpt: str | Path | None = None, sampling: dict | None = None) -> Resolved:
    """Method ``method``'s class, its checkpoint (``ckpt``, else ``default_checkpoint``) and
    its policy loaded with ``sampling`` (checked first), with errors that say what to do."""
    sampling = dict(sampling or {})
    cls = load_method(method)
    check_sampling(cls, sampling)
    if not needs_checkpoint(method):  # a reference row (stand still, the expert) loads none
        return Resolved(cls, None, cls.load(None, **sampling))
    path = Path(ckpt) if ckpt else default_checkpoint(method)
    if path is None:
        raise ValueError(
            f"no {method} checkpoint: pass --ckpt, or train one with `harness train --method {trained_method(method)}`"
        )
    return Resolved(cls, path, cls.load(path, **sampling))
