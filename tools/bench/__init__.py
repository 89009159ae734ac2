"""Benchmarks: ssgd against PyTorch, and the simulated clutter-clearing benchmark."""
