"""Statistics, curves and reports over the platform's trial data."""

# First, before any module of ours imports numpy: the server package pins numpy's CPU
# kernels, so what analysis re-simulates has the server's last bits.
import server  # noqa: F401
