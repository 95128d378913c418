"""The Memory human: expects the robot to repeat its average motion of the last 3 interactions."""

from __future__ import annotations

import numpy as np

from server.humans.base import Memory, Moment, SimulatedHuman
from server.sim.agents import ROBOT
from server.sim.scenarios.base import Scenario

REMEMBERED = 3


def predict(
    history: np.ndarray, robot_now: np.ndarray, t: int, stride: int, horizon: int, car: bool
) -> np.ndarray:
    """The robot's expected states ``(H + 1, 4)`` from control step ``t`` on.

    history : (k, T + 1, 4) the robot's states in past interactions (control rate).
    The robot is expected to move from where it is now as it moved, on
    average, from step ``t`` of those interactions: the mean displacement
    from their step ``t`` is added to its current position; speed (or
    velocity) is the mean, heading the circular mean. Past the end of the
    remembered interactions the last state holds.
    """
    history = np.asarray(history, dtype=float)
    last = history.shape[1] - 1
    idx = np.minimum(t + stride * np.arange(horizon + 1), last)
    now = np.minimum(t, last)
    shift = history[:, idx, :2] - history[:, now, None, :2]  # (k, H + 1, 2)
    out = np.empty((horizon + 1, 4))
    out[:, :2] = robot_now[:2] + shift.mean(axis=0)
    if car:
        heading = history[:, idx, 2]
        out[:, 2] = np.arctan2(np.sin(heading).mean(axis=0), np.cos(heading).mean(axis=0))
        out[:, 3] = history[:, idx, 3].mean(axis=0)
    else:
        out[:, 2:] = history[:, idx, 2:].mean(axis=0)
    out[0] = robot_now
    return out


class MemoryHuman(SimulatedHuman):
    """Best-responds to the robot's average trajectory over its last 3 interactions.

    Before it has seen any, it expects the robot to keep its speed and heading.
    """

    name = "memory"

    def __init__(self, scenario: Scenario, config=None) -> None:  # type: ignore[no-untyped-def]
        super().__init__(scenario, config)
        self.car = scenario.robot.kind == "car"

    def initial_memory(self) -> Memory:
        return {**super().initial_memory(), "history": []}

    def end_interaction(
        self, memory: Memory, states: np.ndarray, points: float | None = None
    ) -> Memory:
        mem = super().end_interaction(memory, states, points)
        robot = np.asarray(states, dtype=float)[:, ROBOT].round(6).tolist()
        mem["history"] = [*memory["history"], robot][-REMEMBERED:]
        return mem

    def expected_robot(self, now: Moment, memory: Memory, rng: np.random.Generator) -> np.ndarray:
        if not memory["history"]:
            return self.constant_velocity(now.state[ROBOT])
        robot = now.state[ROBOT]
        return predict(memory["history"], robot, now.t, self.stride, self.horizon, self.car)
