"""A within-subject run: each simulated person meets several robots in turn (section 6).

Each person is one simulated human who meets the robots in the order given,
``interactions`` times each, and keeps what they learned from one robot to
the next, as a participant of the drone study does. Person ``p`` has its own
starts (``start_state([seed, p], i)``), the same for every robot it meets, so
its interactions are paired by number across robots; and its own generators.
People with the same type and order run in lockstep through the same closed
loop as every other interaction (``episode.run_batch``).

A ``Within`` job has what ``experiment.run_jobs`` needs of a job (``run``,
``__call__``, ``size``, ``robot``, ``setting``), so it runs in local
processes or on a Dask cluster like the simulation experiment's.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from server import humans, planners
from server.humans.episode import run_batch
from server.humans.experiment import _tag, start_state
from server.humans.population import Person, Population, load
from server.sim import allocator, scenarios


def person_seed(seed: int, person: int) -> int:
    """The seed of person ``person``'s starts: one per person, derived from the run's."""
    return seed * 1000 + person


@dataclass(frozen=True)
class Within:
    human: str
    people: tuple[int, ...]  # person numbers (they name the person's seed)
    order: tuple[str, ...]  # the robots, in the order these people meet them
    interactions: int
    seed: int
    setting: str = "drone"
    # For a population type, each person's parameters (``Person`` as data), by person number.
    persons: tuple[tuple[int, tuple[tuple[str, float], ...]], ...] = ()

    @property
    def robot(self) -> str:  # the Dask key names a job by its first robot
        return self.order[0]

    @property
    def size(self) -> int:
        return len(self.people) * len(self.order) * self.interactions

    def __call__(self, ticks: Any = None) -> list[dict[str, Any]]:
        return self.run((lambda: ticks.put(1)) if ticks is not None else None)

    def run(self, tick: Callable[[], None] | None) -> list[dict[str, Any]]:
        """One row per interaction: person, human, robot, block (1, 2, ...), number, outcome."""
        allocator.tune()
        sc = scenarios.get(self.setting)
        params = {p: Person.from_dict(dict(v)) for p, v in self.persons}
        people = [
            humans.make(self.human, sc, person=params[p]) if p in params
            else humans.make(self.human, sc)
            for p in self.people
        ]  # fmt: skip
        h_mems = [p.initial_memory() for p in people]
        h_rngs = [np.random.default_rng([self.seed, 2, p, _tag(self.human)]) for p in self.people]
        rows: list[dict[str, Any]] = []
        for block, robot in enumerate(self.order, start=1):
            planner = planners.make(robot, sc)
            p_mems = [planner.initial_memory() for _ in people]
            r_rngs = [np.random.default_rng([self.seed, 1, p, _tag(robot)]) for p in self.people]
            for i in range(1, self.interactions + 1):
                starts = np.stack(
                    [start_state(person_seed(self.seed, p), i, self.setting) for p in self.people]
                )
                episodes = run_batch(sc, starts, planner, p_mems, r_rngs, people, h_mems, h_rngs)
                for w, ep in enumerate(episodes):
                    p_mems[w], h_mems[w] = ep.robot_memory_after, ep.human_memory_after
                    record = ep.metrics
                    rows.append(
                        {
                            "person": f"{self.human}-{self.people[w]}", "human": self.human,
                            "robot": robot, "block": block, "interaction": i,
                            "robot_reversed_s": record["robot_reversed_s"],
                            "lane_progress_m": record["lane_progress_m"],
                            "first": record["first"], "collision": int(record["collision"]),
                        }
                    )  # fmt: skip
                    if tick is not None:
                        tick()
        return rows


def balanced(
    human: str,
    people: int,
    robots: tuple[str, ...],
    interactions: int,
    seed: int,
    setting: str,
    population: Population | None = None,
) -> list[Within]:
    """``people`` persons of type ``human``, the robots' order alternating (balanced); a
    population type's persons drawn from ``population`` (the same draws for any robots)."""
    orders = [robots, robots[::-1]]
    drawn: dict[int, tuple[tuple[str, float], ...]] = {}
    if humans.takes_person(human):
        pop = population if population is not None else load()
        draws = pop.draw(np.random.default_rng([seed, 3, _tag(human)]), people)
        drawn = {p: tuple(sorted(d.to_dict().items())) for p, d in enumerate(draws)}
    jobs = []
    for k in range(min(2, people)):
        mine = tuple(range(k, people, 2))
        persons = tuple((p, drawn[p]) for p in mine if p in drawn)
        jobs.append(Within(human, mine, orders[k], interactions, seed, setting, persons))
    return jobs
