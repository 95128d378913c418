"""One interaction in closed loop: the robot plans every planning step, the human acts."""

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
    """Simulate ``sc.steps`` control steps from ``start`` ``(2, 4)``; both agents then learn.

    The robot replans every planning step and holds its plan's first action
    in between (as online trials do); the human sees the plan made at that
    step, and acts every control step.
    """
    states = np.empty((sc.steps + 1, 2, 4))
    controls = np.empty((sc.steps, 2, 2))
    states[0] = start
    memory = dict(robot_memory)
    memory.update(step=0, prev=None)
    u_r = None
    for t in range(sc.steps):
        s = states[t]
        plan = None
        if t % planner.stride == 0 or u_r is None:
            plan = planner.plan(s, memory, robot_rng, advance=planner.stride)
            u_r, memory = plan.actions[0], plan.memory
        u_h, human_memory = human.act(s, human_memory, plan and plan.prediction, human_rng, t)
        controls[t, ROBOT], controls[t, HUMAN] = u_r, u_h
        states[t + 1] = world.step_worlds(sc, s, controls[t])
    return Episode(
        states,
        controls,
        planner.end_interaction(memory, states),
        human.end_interaction(human_memory, states),
    )
