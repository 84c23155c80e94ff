"""Benchmark harness for text-driven physics-based humanoid control."""

from harness.kernels import pin_kernels as _pin_kernels

# before numpy or torch loads: both read their kernel choice once (harness/kernels.py says why)
_pin_kernels()
