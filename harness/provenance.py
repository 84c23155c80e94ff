"""What every result file records: the command, config, data hash and code version."""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import os
import platform
import subprocess
import sys
from importlib import metadata
from pathlib import Path

from harness.kernels import PINS, cpuinfo_field

_PACKAGES = ("harness", "mujoco", "numpy", "torch", "rerun-sdk", "pandas", "scipy", "transformers")
_ARGS: list[str] | None = None


def set_command(args: list[str]) -> None:
    """The CLI records its arguments here (``sys.argv`` is wrong when ``main`` is called from Python)."""
    global _ARGS
    _ARGS = list(args)


def code_version() -> str:
    """``git describe`` of the source tree (with -dirty), else the package version."""
    here = Path(__file__).resolve().parent
    try:
        out = subprocess.run(
            ["git", "describe", "--always", "--dirty", "--abbrev=12"],
            cwd=here, capture_output=True, text=True, timeout=10, check=True,
        )  # fmt: skip
        return out.stdout.strip()
    except (OSError, subprocess.SubprocessError):
        try:
            return "harness-" + metadata.version("harness")
        except metadata.PackageNotFoundError:
            return "unknown"


def package_versions() -> dict[str, str]:
    versions = {"python": platform.python_version()}
    for name in _PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            pass
    return versions


def numerics() -> dict[str, str]:
    """The CPU and the kernels its libraries picked for it. Floating-point results depend on
    them, not only on the package versions: OpenBLAS chooses its kernels by CPU (Haswell's on an
    AVX2 machine, SkylakeX's with AVX-512), and so does torch; one procedural library built on
    two CPUs of the same packages differed in its data hash (docs/motion.md, "Across machines").
    Also which SIMD targets numpy dispatches to and which kernel pins (harness/kernels.py) are set."""
    out = {"machine": platform.machine(), "cpu": _cpu_model()}
    try:
        from threadpoolctl import threadpool_info

        for lib in threadpool_info():
            if lib.get("user_api") == "blas" and "numpy" in lib.get("filepath", ""):
                out["numpy_blas"] = " ".join(
                    str(lib.get(k)) for k in ("internal_api", "version", "architecture")
                )
    except ImportError:
        pass
    if "numpy" in sys.modules:  # the SIMD targets numpy dispatches to here (harness/kernels.py pins them)
        try:
            from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__
        except ImportError:  # numpy 1.x keeps them elsewhere
            pass
        else:
            out["numpy_simd"] = " ".join(f for f in __cpu_dispatch__ if __cpu_features__.get(f))
    pinned = {k: os.environ[k] for k in PINS if k in os.environ}
    out["kernel_pins"] = " ".join(f"{k}={v}" for k, v in pinned.items()) or "none"
    if "torch" in sys.modules:  # only where the command uses it (importing it takes seconds)
        torch = sys.modules["torch"]
        out["torch_cpu"] = torch.backends.cpu.get_cpu_capability()
    return out


def _cpu_model() -> str:
    return cpuinfo_field("model name") or platform.processor() or "unknown"


def config_hash(config: dict) -> str:
    """Content hash of a JSON-serialisable config (key order does not matter)."""
    text = json.dumps(config, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def provenance(config: dict, data_hash: str | None = None, seed: int | None = None) -> dict:
    """The block written under ``"provenance"`` in every summary.json."""
    return {
        "command": " ".join(["harness", *(_ARGS if _ARGS is not None else sys.argv[1:])]),
        "argv": list(_ARGS) if _ARGS is not None else list(sys.argv),
        "seed": seed,
        "config": config,
        "config_hash": config_hash(config),
        "data_hash": data_hash,
        "code_version": code_version(),
        "packages": package_versions(),
        "numerics": numerics(),
        "created_utc": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
    }
