"""A sweep file (``configs/sweeps/*.toml``): its cells and profiles, read and checked, and
each cell's resolved config. ``harness sweep`` runs the cells; ``harness tables`` and the
pipeline's tables stage read the same files."""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path

PROFILES = ("smoke", "cpu", "paper")
DEFAULT_PROFILE = "cpu"
SWEEPS_DIR = Path(__file__).resolve().parents[2] / "configs" / "sweeps"


@dataclass(frozen=True)
class Cell:
    name: str
    label: str
    method: str  # a registered method, or "physgt" (the Phys-GT row: no training)
    sets: dict = field(default_factory=dict)
    note: str = ""  # why a cell has no result, when its method is not built yet
    scale: float = 1.0  # the profile config's training iterations times this (a compute curve)
    # inference settings its runs pass to `harness run` (flag = value): a choice `harness tune`
    # made on val, named beside the cell; keyed into its runs, not into its training
    sampling: dict = field(default_factory=dict)
    # another collection this cell trains on, in place of the sweep's --data: a directory beside
    # it made with `harness collect --base` of it (a DAgger round, noisier train episodes, joined
    # episodes); its runs read the sweep's data, the evaluator's own
    data: str = ""


@dataclass(frozen=True)
class Sweep:
    path: Path
    name: str
    tables: tuple[str, ...]
    cells: tuple[Cell, ...]
    profiles: dict
    footer: str = ""

    def profile(self, name: str) -> dict:
        if name not in self.profiles:
            raise ValueError(f"{self.path}: no profile {name!r}; it has {', '.join(self.profiles)}")
        return self.profiles[name]


def project_file(path: str | Path, directory: Path) -> Path:
    """``path`` itself, or for a bare name (``comparison``) the project's file ``directory/<name>.toml``."""
    path = Path(path)
    named = directory / f"{path}.toml"
    if path.exists() or path.suffix or len(path.parts) != 1 or not named.is_file():
        return path
    try:  # as the project names it, when run from its checkout (summaries record the path)
        return named.relative_to(Path.cwd().resolve())
    except ValueError:
        return named


def sweep_path(path: str | Path) -> Path:
    """``path`` itself, or for a bare name (``comparison``) the project's sweep file of that name."""
    return project_file(path, SWEEPS_DIR)


def read_sweep(path: str | Path) -> Sweep:
    path = sweep_path(path)
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ValueError(f"{path}: no such sweep file") from None
    except tomllib.TOMLDecodeError as err:
        raise ValueError(f"{path}: invalid TOML ({err})") from None
    unknown = sorted(set(doc) - {"name", "tables", "cells", "profiles", "footer", "description"})
    if unknown:
        raise ValueError(f"{path}: unknown key(s) {unknown}")
    cells = []
    for i, c in enumerate(doc.get("cells", []), start=1):
        bad = sorted(set(c) - {"name", "label", "method", "set", "note", "scale", "sampling", "data"})
        if bad or "name" not in c or "method" not in c:
            raise ValueError(f"{path}, cell {i}: needs name and method (and optional label, set, note, scale, "
                             f"sampling, data); unknown {bad}")  # fmt: skip
        data = c.get("data", "")
        if not isinstance(data, str) or "/" in data or data in (".", ".."):
            raise ValueError(f"{path}, cell {c['name']}: data must be the name of a directory beside the "
                             f"sweep's --data (e.g. \"physgt_d1\"), got {data!r}")  # fmt: skip
        if data and c["method"] == "physgt":
            raise ValueError(
                f"{path}, cell {c['name']}: the Phys-GT row is the sweep's --data; no data of its own"
            )
        sampling = c.get("sampling", {})
        if not isinstance(sampling, dict) or any(isinstance(v, dict | list) for v in sampling.values()):
            raise ValueError(f"{path}, cell {c['name']}: sampling must be a table of option = value")
        scale = c.get("scale", 1.0)
        if isinstance(scale, bool) or not isinstance(scale, int | float) or scale <= 0:
            raise ValueError(f"{path}, cell {c['name']}: scale must be a positive number, got {scale!r}")
        cells.append(Cell(c["name"], c.get("label", c["name"]), c["method"], dict(c.get("set", {})),
                          c.get("note", ""), float(scale), dict(sampling), data))  # fmt: skip
    if not cells:
        raise ValueError(f"{path}: no [[cells]]")
    names = [c.name for c in cells]
    if len(set(names)) != len(names):
        raise ValueError(f"{path}: two cells share a name")
    profiles = doc.get("profiles", {})
    for name, prof in profiles.items():
        bad = sorted(
            set(prof) - {"config", "set", "run", "seeds", "split", "perturb", "perturb_run", "rates"}
        )
        if bad:
            raise ValueError(
                f"{path}, profile {name}: unknown key(s) {bad}; known: config, set, run, seeds, split, perturb, "
                "perturb_run, rates"
            )
        if "rates" in prof and not isinstance(prof["rates"], str):
            raise ValueError(f"{path}, profile {name}: rates must be the path of a rates file (a string)")
        if "perturb" in prof:  # every row's falls under these pushes too (harness.rollout.perturb)
            from harness.rollout.perturb import parse_perturb

            try:
                parse_perturb(prof["perturb"])
            except ValueError as err:
                raise ValueError(f"{path}, profile {name}: perturb: {err}") from None
        if prof.get("split", "test") not in ("test", "val"):
            raise ValueError(f"{path}, profile {name}: split must be 'test' or 'val', got {prof['split']!r}")
    return Sweep(path, doc.get("name", path.stem), tuple(doc.get("tables", [])), tuple(cells), profiles,
                 doc.get("footer", ""))  # fmt: skip


def resolved_config(cell: Cell, prof: dict, seed: int) -> dict:
    """The cell's full config (base config file, profile overrides, cell overrides, seed),
    validated by the method's own config class."""
    from dataclasses import asdict

    from harness.config import load
    from harness.methods import load_method, trained_method
    from harness.resolve import config_path

    method = trained_method(cell.method)
    cls = load_method(method)
    cfg = load(
        cls.config_class, config_path(method, prof.get("config", "cpu")), cell_overrides(cell, prof, seed)
    )
    # the config's own key (to_dict: a field added later is left out at the default that trains
    # what was trained before it, so a cached training keeps its key)
    return cfg.to_dict() if hasattr(cfg, "to_dict") else asdict(cfg)


def cell_overrides(cell: Cell, prof: dict, seed: int) -> dict:
    """The config fields a cell sets over its profile's config file: the profile's overrides
    for the method ([profiles.P.set.mind]), the cell's own, the seed, and with ``scale`` the
    iterations (the resolved ``iters`` times ``scale``, rounded)."""
    from harness.config import load
    from harness.methods import load_method, trained_method
    from harness.resolve import config_path

    method = trained_method(cell.method)
    overrides = {**prof.get("set", {}).get(method, {}), **cell.sets, "seed": seed}
    if cell.scale != 1.0:
        cls = load_method(method)
        base = load(cls.config_class, config_path(method, prof.get("config", "cpu")), overrides)
        overrides["iters"] = max(1, round(base.iters * cell.scale))
    return overrides
