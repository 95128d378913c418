"""CPU time of a server's processes, and of the PostgreSQL server, read from ``/proc``.

What a request costs in CPU depends far less on the machine's other load than its
latency does, so the benchmarks report both. Every reading is 0 where there is no
``/proc``.
"""

from __future__ import annotations

import os

TICK = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100


def _stat(pid: int | str) -> list[str] | None:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()
    except OSError:
        return None


def children(pid: int) -> list[int]:
    """The processes whose parent is ``pid``."""
    if not os.path.isdir("/proc"):
        return []
    kids = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            fields = _stat(entry)
            if fields is not None and int(fields[1]) == pid:
                kids.append(int(entry))
    return kids


def cpu_s(pid: int) -> float:
    """User and system CPU seconds of a process so far (0 once it is gone)."""
    fields = _stat(pid)
    return 0.0 if fields is None else (int(fields[11]) + int(fields[12])) / TICK


def postgresql_cpu_s() -> float:
    """CPU seconds of every PostgreSQL process on the machine so far, the backends that
    have exited included (their parent, the postmaster, has them as its children's)."""
    if not os.path.isdir("/proc"):
        return 0.0
    total = 0.0
    for entry in os.listdir("/proc"):
        if not entry.isdigit() or _comm(entry) != "postgres":
            continue
        fields = _stat(entry)
        if fields is None:
            continue
        total += (int(fields[11]) + int(fields[12])) / TICK
        if _comm(int(fields[1])) != "postgres":  # the postmaster: add its reaped children
            total += (int(fields[13]) + int(fields[14])) / TICK
    return total


def _comm(pid: int | str) -> str:
    try:
        with open(f"/proc/{pid}/comm") as f:
            return f.read().strip()
    except OSError:
        return ""


class ServerCpu:
    """CPU time of a server's serving processes (event loops) and of the processes beside
    them (simulation pools, planning), the process tree walked at each reading (a pool
    starts its processes when it is first given work)."""

    def __init__(self, server: int, workers: int) -> None:
        self.server = server
        self.serving_depth = 0 if workers == 1 else 1  # uvicorn's workers are children

    def read(self) -> tuple[float, float]:
        """(serving, beside) CPU seconds so far."""
        serving = beside = 0.0
        level = [self.server]
        for depth in range(3):
            if depth == self.serving_depth:
                serving = sum(map(cpu_s, level))
            elif depth > self.serving_depth:
                beside += sum(map(cpu_s, level))
            level = [k for p in level for k in children(p)]
        return serving, beside
