"""Benchmarks of the reference implementation; run as ``python -m benchmarks.NAME``."""
