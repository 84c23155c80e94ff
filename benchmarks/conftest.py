"""Speed benchmarks (pytest-benchmark). Run with ``tox -e bench`` or
``python -m pytest benchmarks --benchmark-only``; ``python benchmarks/report.py FILE``
turns the JSON into the ratios quoted in the README."""
