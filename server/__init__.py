"""influence-study: the platform's server side (simulation, planners, study engine, API)."""

import os
import sys
import warnings
from importlib.metadata import PackageNotFoundError, version

# One set of numbers on every x86-64 processor with AVX2. Where a processor has AVX-512,
# numpy runs its float64 sin, tan, exp, log, ... in AVX-512 kernels whose last bits
# differ from its AVX2 ones and from the C library the compiled kernels call
# (sim/kernels.py): a trial simulated there would replay differently elsewhere. So numpy's
# AVX-512 targets are switched off before it is imported; every process of ours (the
# simulation pool, a LocalCluster's workers) inherits the setting. Names of numpy 2.4
# (X86_V4) and of 1.26 (AVX512_*) both: a name a release does not know costs an
# ImportWarning, which Python ignores unless asked.
NUMPY_FEATURES_OFF = (
    "X86_V4 AVX512F AVX512CD AVX512_KNL AVX512_KNM AVX512_SKX AVX512_CLX AVX512_CNL "
    "AVX512_ICL AVX512_SPR"
)
# OpenBLAS (numpy's and scipy's `@`, `dot`, solvers) picks its kernels by processor too,
# and a trial's numbers depend on them: 36 trials hashed differently with its AVX-512
# (SkylakeX) kernels and its AVX2 (Haswell) ones. Haswell's run on every processor with
# AVX2; on one without, OpenBLAS keeps its own choice rather than fault.
BLAS_CORE = "Haswell"


def _has_avx2() -> bool:
    try:
        with open("/proc/cpuinfo", encoding="ascii", errors="replace") as f:
            return any(line.startswith("flags") and " avx2" in line for line in f)
    except OSError:  # not Linux: left to the libraries
        return False


os.environ.setdefault("NPY_DISABLE_CPU_FEATURES", NUMPY_FEATURES_OFF)
if _has_avx2():
    os.environ.setdefault("OPENBLAS_CORETYPE", BLAS_CORE)
if "numpy" in sys.modules:  # imported before us: the setting came too late
    warnings.warn(
        "numpy was imported before the server package, so its and OpenBLAS's AVX-512 kernels "
        "may run and a trial's last bits may differ from a server's; import server first, or set "
        f"NPY_DISABLE_CPU_FEATURES='{NUMPY_FEATURES_OFF}' and OPENBLAS_CORETYPE={BLAS_CORE}",
        RuntimeWarning,
        stacklevel=2,
    )

try:
    __version__ = version("influence-study")
except PackageNotFoundError:  # running from a source tree without an install
    __version__ = "0.0.0"
