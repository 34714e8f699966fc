"""Benchmarks of the reference implementation (issue 4); run as ``python -m benchmarks.NAME``."""
