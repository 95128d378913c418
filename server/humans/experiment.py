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

A human drawn from a population (``humans.takes_person``) is named
``<type>#<i>``: person ``i`` of that type, whose parameters travel with the
run (``people``: name -> ``Person`` as data), so a run, and its replay, does
not depend on a population file being at hand (``people_of`` draws them).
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
from server.humans.episode import run_batch
from server.humans.population import Person, Population
from server.planners.config import PlannerConfig
from server.sim import allocator, scenarios
from server.sim.records import Interaction

SETTING = "highway"
# What a trial row keeps of the memories: the planner's name and count, the belief, and a
# learner's person and evidence.
KEPT_MEMORY = ("planner", "interactions", "log_belief", "person", "gave_way", "held_on", "radii")
# Who takes part by default, by what the human is: with a driver, the paper's 4 x 5 of
# section 5 and the people who learn from outcomes; with a person on foot, the drone study's
# two robots (section 6), the paper's humans who can walk (cloned humans drive) and both
# learners. Any registered setting gets one of the two.
DEFAULTS = {
    "car": (
        ("stackelberg", "noise", "state-entropy", "belief-entropy"),
        ("bc-first4", "bc-last4", "stackelberg", "memory", "belief", "outcome-learner"),
    ),
    "point": (
        ("stackelberg", "belief-entropy"),
        ("stackelberg", "memory", "belief", "outcome-learner", "threshold-learner"),
    ),
}
PEOPLE = 10  # people of each population type in a run, unless told otherwise


def default_participants(setting: str) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """The robots and the human types ``influence simulate --setting`` runs by default."""
    return DEFAULTS[scenarios.get(setting).human.kind]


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


def human_type(name: str) -> str:
    """The registered type of a run's human (``"outcome-learner#3"`` -> ``"outcome-learner"``)."""
    return name.partition("#")[0]


def people_of(
    human_types: Sequence[str], population: Population, n: int, seed: int
) -> tuple[list[str], dict[str, dict[str, float]]]:
    """The run's humans with each population type as ``n`` people ``<type>#<i>``, and their
    parameters: person ``i`` of a type is the same draw whichever robots it meets."""
    names: list[str] = []
    people: dict[str, dict[str, float]] = {}
    for h in human_types:
        if not humans.takes_person(h):
            names.append(h)
            continue
        drawn = population.draw(np.random.default_rng([seed, 3, _tag(h)]), n)
        for i, person in enumerate(drawn):
            names.append(f"{h}#{i}")
            people[f"{h}#{i}"] = person.to_dict()
    return names, people


def make_human(
    name: str, sc: Any, config: PlannerConfig, people: dict[str, dict[str, float]] | None
) -> Any:
    """The simulated human a run names (see ``people_of``)."""
    kind = human_type(name)
    if people and name in people:
        return humans.make(kind, sc, config, Person.from_dict(people[name]))
    return humans.make(kind, sc, config)


def run_pair(
    robot: str,
    human: str,
    interactions: int,
    seed: int,
    tick: Callable[[], None] | None = None,
    setting: str = SETTING,
    params: dict[str, Any] | None = None,
    people: dict[str, dict[str, float]] | None = None,
) -> list[Interaction]:
    """``interactions`` interactions of one robot with one simulated human, in order.

    ``params`` are ``PlannerConfig`` values for both the robot and the human.
    """
    return run_group(robot, [human], interactions, seed, tick, setting, params, people)[0]


def run_group(
    robot: str,
    human_types: Sequence[str],
    interactions: int,
    seed: int,
    tick: Callable[[], None] | None = None,
    setting: str = SETTING,
    params: dict[str, Any] | None = None,
    people: dict[str, dict[str, float]] | None = None,
) -> list[list[Interaction]]:
    """One robot with each of several humans, the pairs in lockstep (``episode.run_batch``).

    Every pair keeps its own planner memory, human memory and generators, so
    each pair's interactions are exactly what ``run_pair`` gives it alone.
    """
    allocator.tune()  # a Dask worker or a library caller may not have yet
    sc = scenarios.get(setting)
    config = PlannerConfig.from_dict(params or {})
    planner = planners.make(robot, sc, config)
    who = [make_human(h, sc, config, people) for h in human_types]
    robot_rngs = [np.random.default_rng([seed, 1, _tag(robot, h)]) for h in human_types]
    human_rngs = [np.random.default_rng([seed, 2, _tag(robot, h)]) for h in human_types]
    p_mems = [planner.initial_memory() for _ in who]
    h_mems = [person.initial_memory() for person in who]
    out: list[list[Interaction]] = [[] for _ in who]
    for i in range(1, interactions + 1):
        start = start_state(seed, i, setting)
        starts = np.repeat(start[None], len(who), axis=0)
        episodes = run_batch(sc, starts, planner, p_mems, robot_rngs, who, h_mems, human_rngs)
        for w, (h, ep) in enumerate(zip(human_types, episodes, strict=True)):
            p_mems[w], h_mems[w] = ep.robot_memory_after, ep.human_memory_after
            assert h_mems[w] is not None  # a simulated human always has one
            states, controls = ep.states.round(4).tolist(), ep.controls.round(5).tolist()
            kept = (_keep(p_mems[w]), _keep(h_mems[w]))
            out[w].append(
                Interaction(
                    robot, h, i, trial_seed(seed, i), states, controls, ep.metrics, *kept, setting
                )
            )
            if tick is not None:
                tick()
    return out


@dataclass(frozen=True)
class Job:
    """One robot's runs with several humans, as data that travels to a worker or Dask."""

    robot: str
    humans: tuple[str, ...]
    interactions: int
    seed: int
    setting: str
    params: tuple[tuple[str, Any], ...] = ()
    people: tuple[tuple[str, tuple[tuple[str, float], ...]], ...] = ()  # see ``people_of``

    def __call__(self, ticks: Any = None) -> list[list[Interaction]]:
        tick = (lambda: ticks.put(1)) if ticks is not None else None
        return self.run(tick)

    def run(self, tick: Callable[[], None] | None) -> list[list[Interaction]]:
        return run_group(
            self.robot, self.humans, self.interactions, self.seed, tick, self.setting,
            dict(self.params), {name: dict(p) for name, p in self.people},
        )  # fmt: skip

    @property
    def size(self) -> int:
        return self.interactions * len(self.humans)


def _local(job: Job, ticks: Any) -> list[list[Interaction]]:
    return job(ticks)


def check(robots: Sequence[str], human_types: Sequence[str], interactions: int, setting: str):  # type: ignore[no-untyped-def]
    """Refuse unknown names and impossible runs, with a message."""
    scenarios.get(setting)
    for r in robots:
        if r not in planners.names():
            raise ValueError(f"unknown robot {r!r}; choose from {', '.join(planners.names())}")
    for name in human_types:
        h = human_type(name)
        if h not in humans.names():
            raise ValueError(f"unknown human {h!r}; choose from {', '.join(humans.names())}")
        if h.startswith("bc-") and scenarios.get(setting).human.kind != "car":
            raise ValueError(f"{h} is a cloned driver; it cannot take part in {setting!r}")
        humans.make(h, scenarios.get(setting))  # a human that cannot take part says why
    if interactions < 1:
        raise ValueError("--interactions must be at least 1")


def run_jobs(
    jobs: Sequence[Job],
    processes: int | None = None,
    progress: Callable[[int], None] | None = None,
    scheduler: str | None = None,
) -> list[list[list[Interaction]]]:
    """Run every job; ``progress(n)`` hears of ``n`` more interactions done. Results in order."""
    if scheduler:
        return _run_dask(jobs, scheduler, progress)
    processes = processes or os.cpu_count() or 1
    if processes == 1 or len(jobs) == 1:
        tick = (lambda: progress(1)) if progress else None
        return [job.run(tick) for job in jobs]
    with Manager() as manager, ProcessPoolExecutor(processes) as pool:
        ticks = manager.Queue()
        futures = [pool.submit(_local, job, ticks) for job in jobs]
        remaining = sum(job.size for job in jobs)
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


def _run_dask(
    jobs: Sequence[Job], scheduler: str, progress: Callable[[int], None] | None
) -> list[list[list[Interaction]]]:
    """The jobs on a Dask distributed cluster; progress moves a job at a time."""
    try:
        from distributed import Client, as_completed
    except ImportError:  # the extra is installed with the tests
        raise ValueError(
            "--scheduler needs dask's distributed package: pip install distributed"
        ) from None
    with Client(scheduler) as client:
        futures = [
            client.submit(job, key=f"job-{i}-{job.robot}-{job.setting}", pure=False)
            for i, job in enumerate(jobs)
        ]
        sizes = {f.key: job.size for f, job in zip(futures, jobs, strict=True)}
        for future in as_completed(futures):
            future.result()  # raises the worker's error here, with its traceback
            if progress:
                progress(sizes[future.key])
        return [f.result() for f in futures]


def frozen_people(
    people: dict[str, dict[str, float]] | None,
) -> tuple[tuple[str, tuple[tuple[str, float], ...]], ...]:
    """``people`` as a Job carries them (hashable, ordered)."""
    return tuple((k, tuple(sorted(v.items()))) for k, v in sorted((people or {}).items()))


def groups(
    robots: Sequence[str],
    human_types: Sequence[str],
    interactions: int,
    seed: int,
    setting: str,
    params: tuple[tuple[str, Any], ...] = (),
    people: dict[str, dict[str, float]] | None = None,
) -> list[Job]:
    """One job per robot, with every human in lockstep."""
    carried = frozen_people({h: p for h, p in (people or {}).items() if h in human_types})
    return [
        Job(r, tuple(human_types), interactions, seed, setting, params, carried) for r in robots
    ]


def by_pair(jobs: Sequence[Job], results: Sequence[list[list[Interaction]]]) -> dict:  # type: ignore[type-arg]
    """``{(robot, human): interactions}`` from the jobs' results."""
    return {
        (job.robot, h): pair
        for job, result in zip(jobs, results, strict=True)
        for h, pair in zip(job.humans, result, strict=True)
    }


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
    people: dict[str, dict[str, float]] | None = None,
) -> list[Interaction]:
    """Every robot x human pair; the interactions ordered by human, robot (as listed), number.

    ``people``: the parameters of each human drawn from a population (``people_of``)."""
    check(robots, human_types, interactions, setting)
    frozen = tuple(sorted((params or {}).items()))
    PlannerConfig.from_dict(dict(frozen))
    jobs = groups(robots, human_types, interactions, seed, setting, frozen, people)
    pairs = by_pair(jobs, run_jobs(jobs, processes, progress, scheduler))
    return [x for h in human_types for r in robots for x in pairs[(r, h)]]
