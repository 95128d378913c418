"""The one closed loop every interaction runs through: the online trial's clip and
outcome, the simulation experiment, the live drive and replay.

At each control step the robot's policy acts, then the human's, seeing what
the robot's policy made of the moment (its plans, when it planned), and the
worlds advance together. The loop knows neither planners nor people: a robot
policy is anything with ``act(states, t) -> (controls, plans)``, a human
policy anything with ``act(states, t, plans) -> controls`` (a scripted
manoeuvre, a live person's input, a simulated human). Shapes carry a leading
batch axis of ``B`` worlds, stepped in lockstep.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

from server.sim import world
from server.sim.agents import HUMAN, ROBOT
from server.sim.scenarios.base import Scenario


class RobotPolicy(Protocol):
    def act(self, states: np.ndarray, t: int) -> tuple[np.ndarray, Any]:
        """Controls ``(B, 2)`` at joint states ``(B, 2, 4)`` and step ``t``, and its plans
        (``None`` when it did not plan at this step)."""
        ...


class HumanPolicy(Protocol):
    def act(self, states: np.ndarray, t: int, plans: Any) -> np.ndarray:
        """Controls ``(B, 2)`` at joint states ``(B, 2, 4)`` and step ``t``."""
        ...


def advance(
    sc: Scenario, states: np.ndarray, robot: RobotPolicy, human: HumanPolicy, t: int
) -> tuple[np.ndarray, np.ndarray]:
    """One control step from ``states`` ``(B, 2, 4)``: the controls ``(B, 2, 2)`` (robot,
    then human) and the states they lead to."""
    controls = np.empty((len(states), 2, 2))
    controls[:, ROBOT], plans = robot.act(states, t)
    controls[:, HUMAN] = human.act(states, t, plans)
    return controls, world.step_worlds(sc, states, controls)


def closed_loop(
    sc: Scenario,
    starts: np.ndarray,
    robot: RobotPolicy,
    human: HumanPolicy,
    t0: int,
    steps: int,
) -> tuple[np.ndarray, np.ndarray]:
    """``steps`` control steps from ``starts`` ``(B, 2, 4)`` at step ``t0``.

    Returns
    -------
    states : (B, steps + 1, 2, 4), the starts first.
    controls : (B, steps, 2, 2), robot then human.
    """
    starts = np.asarray(starts, dtype=float)
    states = np.empty((len(starts), steps + 1, 2, 4))
    controls = np.empty((len(starts), steps, 2, 2))
    states[:, 0] = starts
    for k in range(steps):
        controls[:, k], states[:, k + 1] = advance(sc, states[:, k], robot, human, t0 + k)
    return states, controls
