"""Interactions in closed loop: the robot plans every planning step, the human acts.

Several worlds with one planner run in lockstep (``run_batch``), each with its
own human, memories and generators: every planning step plans all of them in
one call, which shares the per-call overhead that is what a plan costs. Each
world's episode is exactly what ``run`` gives it alone.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from server.humans.base import SimulatedHuman
from server.planners.stackelberg import StackelbergPlanner
from server.sim import world
from server.sim.agents import HUMAN, ROBOT
from server.sim.scenarios.base import Scenario


@dataclass(frozen=True)
class Episode:
    """states : (T + 1, 2, 4); controls : (T, 2, 2), robot then human; memories after it."""

    states: np.ndarray
    controls: np.ndarray
    robot_memory: dict[str, Any]
    human_memory: dict[str, Any]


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
    b = len(starts)
    states = np.empty((b, sc.steps + 1, 2, 4))
    controls = np.empty((b, sc.steps, 2, 2))
    states[:, 0] = starts
    memories = [planner.begin_interaction(m) for m in robot_memories]
    human_memories = list(human_memories)
    held = np.zeros((b, 2))
    for t in range(sc.steps):
        s = states[:, t]
        plans = None
        if t % planner.stride == 0:
            plans = planner.plan_batch(s, memories, robot_rngs, planner.stride, human_delays=(0,))
            memories = [p.memory for p in plans]
            held = np.stack([p.actions[0] for p in plans])
        controls[:, t, ROBOT] = held
        for w, person in enumerate(people):
            plan = plans[w] if plans is not None else None
            u, human_memories[w] = person.act(
                s[w], human_memories[w], plan and plan.prediction, human_rngs[w], t,
                plan.options[0] if plan is not None else None,
            )  # fmt: skip
            controls[:, t, HUMAN][w] = u
        states[:, t + 1] = world.step_worlds(sc, s, controls[:, t])
    episodes = []
    for w in range(b):
        robot_after = planner.end_interaction(memories[w], states[w])
        human_after = people[w].end_interaction(human_memories[w], states[w])
        episodes.append(Episode(states[w], controls[w], robot_after, human_after))
    return episodes
