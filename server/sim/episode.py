"""The one closed loop every interaction runs through: the online trial's clip and
outcome, the simulation experiment, the live drive and replay.

At each control step the robot's policy acts, then the human's, seeing what
the robot's policy made of the moment (its plans, when it planned), and the
worlds advance together. The loop knows neither planners nor people: a robot
policy is anything with ``act(states, t) -> (controls, plans)``, a human
policy anything with ``act(states, t, plans) -> controls`` (a scripted
manoeuvre, a live person's input, a simulated human). Shapes carry a leading
batch axis of ``B`` worlds, stepped in lockstep.

Every path records what it ran as one ``Episode``: the states and controls,
what they measure and score, and the memories before and after, which is what
``store.trials.save`` keeps of any kind of trial.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from server.sim import world
from server.sim.agents import HUMAN, ROBOT
from server.sim.outcome import measure, points
from server.sim.scenarios.base import Scenario


@dataclass(frozen=True, kw_only=True)
class Episode:
    """One whole interaction.

    states : (T + 1, 2, 4), the start first.
    controls : (T, 2, 2), robot then human.
    metrics : ``outcome.measure``'s record of the states; ``points`` its score.
    robot_memory_* : the planner's memory before (``None``: a new one) and after.
    human_memory_* : a simulated human's, ``None`` for a person.
    """

    states: np.ndarray
    controls: np.ndarray
    metrics: dict[str, Any]
    points: float
    robot_memory_before: dict[str, Any] | None = None
    robot_memory_after: dict[str, Any] = field(default_factory=dict)
    human_memory_before: dict[str, Any] | None = None
    human_memory_after: dict[str, Any] | None = None

    @classmethod
    def measured(cls, sc: Scenario, states: Any, controls: Any, **memories: Any) -> Episode:
        """The episode of ``states`` and ``controls``, measured and scored in ``sc``."""
        states = np.asarray(states, dtype=float)
        record = measure(sc, states[None]).records()[0]
        return cls(
            states=states, controls=np.asarray(controls, dtype=float), metrics=record,
            points=points(record, sc.dt), **memories,
        )  # fmt: skip

    @property
    def stored_memory(self) -> dict[str, Any]:
        """The memory a trial row keeps: the planner's, with a simulated human's beside it."""
        if self.human_memory_after is None:
            return self.robot_memory_after
        return {"robot": self.robot_memory_after, "human": self.human_memory_after}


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
