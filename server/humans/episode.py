"""Interactions in closed loop: the robot plans every planning step, the human acts.

Several worlds with one planner run in lockstep (``run_batch``), each with its
own human, memories and generators: every planning step plans all of them in
one call, which shares the per-call overhead that is what a plan costs. Each
world's episode is exactly what ``run`` gives it alone.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from server.humans.base import Moment, SimulatedHuman
from server.planners.policy import Replanning
from server.planners.stackelberg import Plan, StackelbergPlanner
from server.sim.episode import Episode, closed_loop
from server.sim.scenarios.base import Scenario


def run(
    sc: Scenario,
    start: np.ndarray,
    planner: StackelbergPlanner,
    robot_memory: dict[str, Any],
    robot_rng: np.random.Generator,
    human: SimulatedHuman,
    human_memory: dict[str, Any],
    human_rng: np.random.Generator,
) -> Episode:
    """Simulate ``sc.steps`` control steps from ``start`` ``(2, 4)``; both agents then learn."""
    return run_batch(
        sc, np.asarray(start)[None], planner, [robot_memory], [robot_rng], [human],
        [human_memory], [human_rng],
    )[0]  # fmt: skip


class People:
    """Simulated humans, one per world, each with its own memory and generator, as one
    human policy of the closed loop: each sees the plan the robot made at that step,
    with its own manoeuvres from the state tracked in the planner's call."""

    def __init__(
        self,
        people: list[SimulatedHuman],
        memories: list[dict[str, Any]],
        rngs: list[np.random.Generator],
    ) -> None:
        self.people, self.memories, self.rngs = people, list(memories), rngs

    def act(self, states: np.ndarray, t: int, plans: list[Plan] | None) -> np.ndarray:
        u = np.empty((len(states), 2))
        for w, person in enumerate(self.people):
            plan = plans[w] if plans is not None else None
            now = Moment(states[w], t, plan and plan.prediction, plan and plan.options[0])
            u[w], self.memories[w] = person.act(now, self.memories[w], self.rngs[w])
        return u


def run_batch(
    sc: Scenario,
    starts: np.ndarray,
    planner: StackelbergPlanner,
    robot_memories: list[dict[str, Any]],
    robot_rngs: list[np.random.Generator],
    people: list[SimulatedHuman],
    human_memories: list[dict[str, Any]],
    human_rngs: list[np.random.Generator],
) -> list[Episode]:
    """``B`` interactions from ``starts`` ``(B, 2, 4)`` in lockstep, one robot planner.

    The robot replans every planning step and holds its plan's first action
    in between (as online trials do); each human sees the plan made at that
    step, with its own manoeuvres from the state tracked in the planner's call.
    """
    robot = Replanning(
        planner, [planner.begin_interaction(m) for m in robot_memories], robot_rngs,
        human_delays=(0,),
    )  # fmt: skip
    human = People(people, human_memories, human_rngs)
    states, controls = closed_loop(sc, starts, robot, human, 0, sc.steps)
    return [
        Episode.measured(
            sc, states[w], controls[w],
            robot_memory_before=robot_memories[w],
            robot_memory_after=planner.end_interaction(robot.memories[w], states[w]),
            human_memory_before=human_memories[w],
            human_memory_after=people[w].end_interaction(human.memories[w], states[w]),
        )
        for w in range(len(starts))
    ]  # fmt: skip
