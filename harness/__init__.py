"""Benchmark harness for text-driven physics-based humanoid control."""
