"""The paper's simulation experiment (section 5): every robot with every simulated human.

Each (robot, human) pair drives ``interactions`` highway interactions in a
row, both keeping what they learn from one to the next. Interaction ``i``
starts from the same randomised state for every pair (the robot always
ahead), so robots are compared on equal footing and ``i`` is the blocking
unit of the repeated-measures analysis. Everything derives from ``seed``:
starts from ``[seed, i]``, each pair's generators from ``seed`` and the two
names, so the result does not depend on the order or the process a pair
runs in.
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
from server.sim import scenarios
from server.sim.outcome import measure

SETTING = "highway"
KEPT_MEMORY = ("planner", "interactions", "log_belief")  # what a trial row keeps of the memories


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


def _tag(*names: str) -> int:
    return zlib.crc32("/".join(names).encode())


def start_state(seed: int, number: int) -> np.ndarray:
    """The start of interaction ``number`` (from 1), the same for every pair."""
    sc = scenarios.get(SETTING)
    return sc.sample_initial(np.random.default_rng([seed, number]))


def trial_seed(seed: int, number: int) -> int:
    """The number a trial row stores: ``seed * 10**6 + number`` (the start is from both)."""
    return seed * 10**6 + number


def _keep(memory: dict[str, Any]) -> dict[str, Any]:
    return {k: memory[k] for k in KEPT_MEMORY if k in memory}


def run_pair(
    robot: str, human: str, interactions: int, seed: int, tick: Callable[[], None] | None = None
) -> list[Interaction]:
    """``interactions`` interactions of one robot with one simulated human, in order."""
    sc = scenarios.get(SETTING)
    planner = planners.make(robot, sc)
    person = humans.make(human, sc)
    robot_rng = np.random.default_rng([seed, 1, _tag(robot, human)])
    human_rng = np.random.default_rng([seed, 2, _tag(robot, human)])
    p_mem, h_mem = planner.initial_memory(), person.initial_memory()
    out = []
    for i in range(1, interactions + 1):
        ep = run(sc, start_state(seed, i), planner, p_mem, robot_rng, person, h_mem, human_rng)
        p_mem, h_mem = ep.robot_memory, ep.human_memory
        record = measure(sc, ep.states[None]).records()[0]
        states, controls = ep.states.round(4).tolist(), ep.controls.round(5).tolist()
        x = Interaction(
            robot,
            human,
            i,
            trial_seed(seed, i),
            states,
            controls,
            record,
            _keep(p_mem),
            _keep(h_mem),
        )
        out.append(x)
        if tick is not None:
            tick()
    return out


def _worker(args: tuple[str, str, int, int, Any]) -> list[Interaction]:
    robot, human, interactions, seed, ticks = args
    return run_pair(robot, human, interactions, seed, (lambda: ticks.put(1)) if ticks else None)


def run_all(
    robots: Sequence[str],
    human_types: Sequence[str],
    interactions: int,
    seed: int,
    processes: int | None = None,
    progress: Callable[[int], None] | None = None,
) -> list[Interaction]:
    """Every robot x human pair, in parallel over ``processes`` (default: every core).

    ``progress(n)`` is told each time ``n`` more interactions are done.
    Returns the interactions ordered by human, robot (as listed) and number.
    """
    for r in robots:
        if r not in planners.names():
            raise ValueError(f"unknown robot {r!r}; choose from {', '.join(planners.names())}")
    for h in human_types:
        if h not in humans.names():
            raise ValueError(f"unknown human {h!r}; choose from {', '.join(humans.names())}")
    if interactions < 1:
        raise ValueError("--interactions must be at least 1")
    pairs = [(r, h) for h in human_types for r in robots]
    processes = processes or os.cpu_count() or 1
    results: dict[tuple[str, str], list[Interaction]] = {}
    if processes == 1:
        for r, h in pairs:
            results[(r, h)] = run_pair(r, h, interactions, seed, progress and (lambda: progress(1)))
    else:
        with Manager() as manager, ProcessPoolExecutor(processes) as pool:
            ticks = manager.Queue()
            futures = {
                pool.submit(_worker, (r, h, interactions, seed, ticks)): (r, h) for r, h in pairs
            }
            remaining = len(pairs) * interactions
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
            results = {pair: f.result() for f, pair in futures.items()}
    return [x for pair in pairs for x in results[pair]]
