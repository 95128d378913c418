"""Benchmarks and the baselines they are measured against (never run by the tests)."""
