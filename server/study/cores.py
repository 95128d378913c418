"""Running independent jobs on every core, in order, with a progress callback."""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor
from typing import Any, TypeVar

Job = TypeVar("Job")
Result = TypeVar("Result")


def each(
    func: Callable[[Job], Result],
    jobs: Iterable[Job],
    processes: int | None = None,
    progress: Callable[[int], None] | None = None,
    chunksize: int = 4,
) -> list[Result]:
    """``func`` of every job, in the jobs' order: in this process when ``processes`` is 1 or
    there is one job, else in a pool of ``processes`` (default: every core); ``progress(1)``
    hears of each job done. ``func`` must be a module-level function (it is pickled)."""
    jobs = list(jobs)
    processes = processes or os.cpu_count() or 1
    results: list[Any] = []
    if processes == 1 or len(jobs) < 2:
        for job in jobs:
            results.append(func(job))
            if progress:
                progress(1)
        return results
    with ProcessPoolExecutor(processes) as pool:
        for r in pool.map(func, jobs, chunksize=chunksize):
            results.append(r)
            if progress:
                progress(1)
    return results
