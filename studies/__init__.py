"""Studies run with ``python -m studies.NAME``: one-off measurements that read rollouts, data and methods to explain a figure (they sit above the evaluators and the methods, and nothing imports them)."""

import harness  # noqa: F401,E402  (its import pins the CPU kernels before numpy loads: harness/kernels.py)
