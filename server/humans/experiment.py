"""The paper's simulation experiments: every robot with every simulated human.

Each (robot, human) pair drives ``interactions`` interactions of one setting
in a row (the highway for section 5, the drone crossing for section 6), both
keeping what they learn from one to the next. Interaction ``i`` starts from
the same randomised state for every pair, so robots are compared on equal
footing and ``i`` is the blocking unit of the repeated-measures analysis.
Everything derives from ``seed``: starts from ``[seed, i]``, each pair's
generators from ``seed`` and the two names, so the result does not depend on
the order, the process or the machine a pair runs on.

Pairs run in local processes, or on a Dask cluster (``scheduler``); either
way the records are identical.
"""

from __future__ import annotations

import os
import queue
import zlib
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from multiprocessing import Manager
from typing import Any

import numpy as np

from server import humans, planners
from server.humans.episode import run
from server.planners.config import PlannerConfig
from server.sim import scenarios
from server.sim.outcome import measure

SETTING = "highway"
KEPT_MEMORY = ("planner", "interactions", "log_belief")  # what a trial row keeps of the memories
# Who takes part in each setting by default: the paper's 4 x 5 on the highway (section 5);
# the drone study's two robots (section 6) with the humans that can walk (cloned humans drive).
DEFAULT_ROBOTS = {
    "highway": ("stackelberg", "noise", "state-entropy", "belief-entropy"),
    "drone": ("stackelberg", "belief-entropy"),
}
DEFAULT_HUMANS = {
    "highway": ("bc-first4", "bc-last4", "stackelberg", "memory", "belief"),
    "drone": ("stackelberg", "memory", "belief"),
}


@dataclass(frozen=True)
class Interaction:
    """One simulated interaction: what a trial row and a trajectory row store."""

    robot: str
    human: str
    number: int  # from 1
    seed: int
    states: list[Any]  # (T + 1, 2, 4), rounded
    controls: list[Any]  # (T, 2, 2)
    metrics: dict[str, Any]
    robot_memory: dict[str, Any]  # after the interaction (the parts worth keeping)
    human_memory: dict[str, Any]
    setting: str = SETTING


def _tag(*names: str) -> int:
    return zlib.crc32("/".join(names).encode())


def start_state(seed: int, number: int, setting: str = SETTING) -> np.ndarray:
    """The start of interaction ``number`` (from 1), the same for every pair."""
    return scenarios.get(setting).sample_initial(np.random.default_rng([seed, number]))


def trial_seed(seed: int, number: int) -> int:
    """The number a trial row stores: ``seed * 10**6 + number`` (the start is from both)."""
    return seed * 10**6 + number


def _keep(memory: dict[str, Any]) -> dict[str, Any]:
    return {k: memory[k] for k in KEPT_MEMORY if k in memory}


def run_pair(
    robot: str,
    human: str,
    interactions: int,
    seed: int,
    tick: Callable[[], None] | None = None,
    setting: str = SETTING,
    params: dict[str, Any] | None = None,
) -> list[Interaction]:
    """``interactions`` interactions of one robot with one simulated human, in order.

    ``params`` are ``PlannerConfig`` values for both the robot and the human.
    """
    sc = scenarios.get(setting)
    config = PlannerConfig.from_dict(params or {})
    planner = planners.make(robot, sc, config)
    person = humans.make(human, sc, config)
    robot_rng = np.random.default_rng([seed, 1, _tag(robot, human)])
    human_rng = np.random.default_rng([seed, 2, _tag(robot, human)])
    p_mem, h_mem = planner.initial_memory(), person.initial_memory()
    out = []
    for i in range(1, interactions + 1):
        start = start_state(seed, i, setting)
        ep = run(sc, start, planner, p_mem, robot_rng, person, h_mem, human_rng)
        p_mem, h_mem = ep.robot_memory, ep.human_memory
        record = measure(sc, ep.states[None]).records()[0]
        states, controls = ep.states.round(4).tolist(), ep.controls.round(5).tolist()
        kept = (_keep(p_mem), _keep(h_mem))
        out.append(
            Interaction(
                robot, human, i, trial_seed(seed, i), states, controls, record, *kept, setting
            )
        )
        if tick is not None:
            tick()
    return out


@dataclass(frozen=True)
class Job:
    """One pair's run, as data that travels to a worker process or a Dask worker."""

    robot: str
    human: str
    interactions: int
    seed: int
    setting: str
    params: tuple[tuple[str, Any], ...] = ()

    def __call__(self, ticks: Any = None) -> list[Interaction]:
        tick = (lambda: ticks.put(1)) if ticks is not None else None
        return run_pair(
            self.robot, self.human, self.interactions, self.seed, tick, self.setting,
            dict(self.params),
        )  # fmt: skip


def _local(job: Job, ticks: Any) -> list[Interaction]:
    return job(ticks)


def check(robots: Sequence[str], human_types: Sequence[str], interactions: int, setting: str):  # type: ignore[no-untyped-def]
    """Refuse unknown names and impossible runs, with a message."""
    scenarios.get(setting)
    for r in robots:
        if r not in planners.names():
            raise ValueError(f"unknown robot {r!r}; choose from {', '.join(planners.names())}")
    for h in human_types:
        if h not in humans.names():
            raise ValueError(f"unknown human {h!r}; choose from {', '.join(humans.names())}")
        if h.startswith("bc-") and scenarios.get(setting).human.kind != "car":
            raise ValueError(f"{h} is a cloned driver; it cannot take part in {setting!r}")
    if interactions < 1:
        raise ValueError("--interactions must be at least 1")


def run_jobs(
    jobs: Sequence[Job],
    processes: int | None = None,
    progress: Callable[[int], None] | None = None,
    scheduler: str | None = None,
) -> list[list[Interaction]]:
    """Run every job; ``progress(n)`` hears of ``n`` more interactions done. Results in order."""
    if scheduler:
        return _run_dask(jobs, scheduler, progress)
    processes = processes or os.cpu_count() or 1
    if processes == 1 or len(jobs) == 1:
        return [job(None) if progress is None else _ticking(job, progress) for job in jobs]
    with Manager() as manager, ProcessPoolExecutor(processes) as pool:
        ticks = manager.Queue()
        futures = [pool.submit(_local, job, ticks) for job in jobs]
        remaining = sum(job.interactions for job in jobs)
        while remaining:
            try:
                ticks.get(timeout=1.0)
            except queue.Empty:
                failed = [f for f in futures if f.done() and f.exception() is not None]
                if failed:
                    raise failed[0].exception() from None  # type: ignore[misc]
                continue
            remaining -= 1
            if progress:
                progress(1)
        return [f.result() for f in futures]


def _ticking(job: Job, progress: Callable[[int], None]) -> list[Interaction]:
    return run_pair(
        job.robot, job.human, job.interactions, job.seed, lambda: progress(1), job.setting,
        dict(job.params),
    )  # fmt: skip


def _run_dask(
    jobs: Sequence[Job], scheduler: str, progress: Callable[[int], None] | None
) -> list[list[Interaction]]:
    """The jobs on a Dask distributed cluster; progress moves a pair at a time."""
    try:
        from distributed import Client, as_completed
    except ImportError:  # the extra is installed with the tests
        raise ValueError(
            "--scheduler needs dask's distributed package: pip install distributed"
        ) from None
    with Client(scheduler) as client:
        futures = [client.submit(job, key=f"pair-{i}-{job.robot}-{job.human}", pure=False)
                   for i, job in enumerate(jobs)]  # fmt: skip
        for future in as_completed(futures):
            future.result()  # raises the worker's error here, with its traceback
            if progress:
                progress(jobs[futures.index(future)].interactions)
        return [f.result() for f in futures]


def run_all(
    robots: Sequence[str],
    human_types: Sequence[str],
    interactions: int,
    seed: int,
    processes: int | None = None,
    progress: Callable[[int], None] | None = None,
    setting: str = SETTING,
    params: dict[str, Any] | None = None,
    scheduler: str | None = None,
) -> list[Interaction]:
    """Every robot x human pair; the interactions ordered by human, robot (as listed), number."""
    check(robots, human_types, interactions, setting)
    frozen = tuple(sorted((params or {}).items()))
    PlannerConfig.from_dict(dict(frozen))
    jobs = [Job(r, h, interactions, seed, setting, frozen) for h in human_types for r in robots]
    results = run_jobs(jobs, processes, progress, scheduler)
    return [x for pair in results for x in pair]
