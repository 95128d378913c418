"""Benchmarks and the baselines they are measured against (never run by the tests)."""

# First, before any module of ours imports numpy: the server package pins numpy's CPU
# kernels, so the numpy baselines have the kernels' last bits.
import server  # noqa: F401
