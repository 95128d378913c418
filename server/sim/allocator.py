"""Keep numpy's temporaries on the heap: glibc's allocator tuned for the planners' sizes.

A planning step makes many short-lived arrays of 0.1-1 MB (pairs x steps).
glibc serves blocks above its mmap threshold (128 KB to start) with fresh
mappings, and trims the top of the heap once enough of it is free, so such
arrays are page-faulted in afresh again and again: measured here, that
triples the cost of a pair-scoring call. Raising both thresholds keeps them
in reused heap memory. It changes no number the code computes, only how fast,
and is a no-op where the C library is not glibc.
"""

from __future__ import annotations

import ctypes
import ctypes.util

M_TRIM_THRESHOLD = -1  # from glibc's malloc.h
M_TOP_PAD = -2
M_MMAP_THRESHOLD = -3

MMAP_THRESHOLD = 32 * 2**20  # glibc's own ceiling for the threshold on 64-bit systems
TRIM_THRESHOLD = 256 * 2**20
TOP_PAD = 16 * 2**20

_tuned: bool | None = None


def tune() -> bool:
    """Apply the thresholds to this process (once); whether the allocator took them."""
    global _tuned
    if _tuned is None:
        _tuned = _apply()
    return _tuned


def _apply() -> bool:
    name = ctypes.util.find_library("c")
    if not name:
        return False
    try:
        libc = ctypes.CDLL(name)
        mallopt = libc.mallopt
    except (OSError, AttributeError):  # not glibc
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    return all(
        mallopt(param, value) == 1
        for param, value in (
            (M_MMAP_THRESHOLD, MMAP_THRESHOLD),
            (M_TRIM_THRESHOLD, TRIM_THRESHOLD),
            (M_TOP_PAD, TOP_PAD),
        )
    )
