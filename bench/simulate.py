"""``influence bench simulate``: the paper's simulation grid, timed, against pair-at-a-time.

The grid is section 5's: every default robot with every default human on the
highway, ``interactions`` interactions each, run as ``influence simulate``
runs it (one job per robot, its humans in lockstep, on local processes). The
issue's target is under 60 s on this 2-core machine.

The baseline, measured in the same run, is the same experiment without the
lockstep: each pair on its own, in one process, over the first
``baseline_interactions`` interactions, against the lockstep groups over the
same interactions in one process. Their ratio is what batching the pairs
buys; that both give the same records is checked, not assumed.
"""

from __future__ import annotations

import json
import os
import platform
import resource
import time
from typing import Any

import numpy as np

from server import humans
from server.humans.experiment import (
    default_participants,
    groups,
    run_all,
    run_jobs,
    run_pair,
)

SETTING = "highway"
TARGET_S = 60.0


def _children_cpu_s() -> float:
    use = resource.getrusage(resource.RUSAGE_CHILDREN)
    return use.ru_utime + use.ru_stime


def run(
    interactions: int = 100,
    seed: int = 0,
    processes: int | None = None,
    baseline_interactions: int = 5,
    progress: bool = True,
) -> dict[str, Any]:
    robots, everyone = default_participants(SETTING)
    # The paper's grid: its four robots and five humans (not the learners drawn from a
    # population, which influence simulate adds as --people persons each).
    people = [h for h in everyone if not humans.takes_person(h)]
    total = len(robots) * len(people) * interactions

    from tqdm import tqdm

    cpu0 = _children_cpu_s()
    t0 = time.perf_counter()
    with tqdm(total=total, unit="interaction", desc="grid", disable=not progress) as bar:
        run_all(robots, people, interactions, seed, processes, bar.update, SETTING)
    grid_s = time.perf_counter() - t0
    grid_cpu_s = _children_cpu_s() - cpu0

    # Same run, one process each: lockstep groups against one pair at a time.
    n = min(baseline_interactions, interactions)
    jobs = groups(robots, people, n, seed, SETTING)
    t0 = time.perf_counter()
    grouped = run_jobs(jobs, processes=1)
    grouped_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    alone = [[run_pair(r, h, n, seed, setting=SETTING) for h in people] for r in robots]
    alone_s = time.perf_counter() - t0
    same = json.dumps(grouped, default=vars) == json.dumps(alone, default=vars)

    return {
        "setting": SETTING,
        "robots": len(robots),
        "humans": len(people),
        "interactions": interactions,
        "processes": processes or os.cpu_count(),
        "grid_wall_s": round(grid_s, 1),
        "grid_cpu_s": round(grid_cpu_s, 1),
        "target_s": TARGET_S,
        "under_target": grid_s < TARGET_S,
        "ms_per_pair_interaction": round(1e3 * grid_cpu_s / total, 1),
        "baseline_interactions": n,
        "lockstep_one_process_s": round(grouped_s, 2),
        "pair_at_a_time_one_process_s": round(alone_s, 2),
        "lockstep_speedup": round(alone_s / grouped_s, 2),
        "lockstep_records_identical": same,
        "cpu_count": os.cpu_count(),
        "python": platform.python_version(),
        "numpy": np.__version__,
    }
