"""The CPU kernel families pinned at start-up, so that x86-64 machines with AVX-512 compute the
bits an AVX2 machine computes.

Why: numpy and torch pick their SIMD loops and BLAS kernels by CPU, and the project's results
(a library, a collection, a training) carry last-bit differences into visibly different clips
and rollouts. Measured on an AVX-512 AMD EPYC (docs/motion.md, "Across machines"): the default
procedural library hashed ``91b321c8a8598518`` with numpy's AVX-512 loops and ``4744445884796b09``,
the AVX2 machine's that the shipped checkpoints were made on, with them off. On an AVX2 machine
every pin below is what the libraries pick anyway, so pinning moves nothing there.
On that AVX-512 machine the default collection also came out to the shipped hash and the
shipped evaluator's embeddings bit for bit (``python -m studies.kernel_check``); an Intel CPU,
where MKL may choose its code by vendor, has not been checked.

``harness/__init__.py`` calls :func:`pin_kernels` before anything imports numpy or torch (both
read these variables once, when they load). A variable the user has set is left as it is, and
``HARNESS_NATIVE_KERNELS=1`` turns the pinning off. What each run got is recorded in its
provenance (``harness.provenance.numerics``).
"""

from __future__ import annotations

import os
import platform
from collections.abc import MutableMapping
from importlib import metadata
from pathlib import Path

# numpy's dispatch targets above x86-64-v3 (numpy 2.x names; naming one the CPU lacks is allowed),
# torch's ATen loops, MKL's and oneDNN's instruction sets (caps, not modes), OpenBLAS's kernels
PINS: dict[str, str] = {
    "NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR",
    "ATEN_CPU_CAPABILITY": "avx2",
    "MKL_ENABLE_INSTRUCTIONS": "AVX2",
    "ONEDNN_MAX_CPU_ISA": "AVX2",
    "OPENBLAS_CORETYPE": "Haswell",
}
OPT_OUT = "HARNESS_NATIVE_KERNELS"
# x86-64-v3's own flags: without them the AVX2 kernels would not run at all
_NEEDED = frozenset({"avx2", "fma", "bmi2"})


def cpuinfo_field(key: str, cpuinfo: str | None = None) -> str | None:
    """The value of ``key`` (``flags``, ``model name``) for /proc/cpuinfo's first processor, or
    of the ``cpuinfo`` text; None where there is none."""
    if cpuinfo is None:
        try:
            cpuinfo = Path("/proc/cpuinfo").read_text()
        except OSError:
            return None
    for line in cpuinfo.splitlines():
        if line.startswith(key):
            return line.split(":", 1)[1].strip()
    return None


def cpu_flags(cpuinfo: str | None = None) -> frozenset[str]:
    """The ``flags`` of /proc/cpuinfo's first processor (empty where there is none)."""
    return frozenset((cpuinfo_field("flags", cpuinfo) or "").split())


def _numpy_2(version: str | None) -> bool:
    """Whether numpy (``version``, else the installed one, read without importing it) is 2.x or later."""
    if version is None:
        try:
            version = metadata.version("numpy")
        except metadata.PackageNotFoundError:
            return False
    return int(version.split(".")[0]) >= 2


def pin_kernels(
    environ: MutableMapping[str, str] | None = None,
    machine: str | None = None,
    flags: frozenset[str] | None = None,
    numpy_version: str | None = None,
) -> dict[str, str]:
    """Set every pin of :data:`PINS` the environment does not set already; returns those set.

    Nothing is set off x86-64, on a CPU without AVX2 and FMA (whose native kernels are older
    than the pins), or when ``HARNESS_NATIVE_KERNELS=1``; numpy's pin only with numpy 2 or later.
    """
    environ = os.environ if environ is None else environ
    if environ.get(OPT_OUT) == "1":
        return {}
    if (machine or platform.machine()).lower() not in ("x86_64", "amd64"):
        return {}
    if not _NEEDED <= (cpu_flags() if flags is None else flags):
        return {}
    done = {}
    for name, value in PINS.items():
        if name == "NPY_DISABLE_CPU_FEATURES" and not _numpy_2(numpy_version):
            continue  # numpy 1.x names its targets otherwise (and warns at import of names it lacks)
        if name not in environ:
            environ[name] = value
            done[name] = value
    return done
