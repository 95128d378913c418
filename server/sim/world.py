"""The joint world of one robot and one human: stepping, contact and rewards.

A world state is ``(..., 2, 4)`` (agent ``ROBOT`` then ``HUMAN``); every
function here is vectorised over the leading axes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from server.sim import dynamics, geometry, rewards
from server.sim.agents import HUMAN, ROBOT
from server.sim.scenarios.base import Scenario


def step_worlds(scenario: Scenario, states: np.ndarray, controls: np.ndarray) -> np.ndarray:
    """Advance worlds ``(..., 2, 4)`` by one step under controls ``(..., 2, 2)``."""
    robot = dynamics.step(
        states[..., ROBOT, :], controls[..., ROBOT, :], scenario.dt, scenario.robot
    )
    human = dynamics.step(
        states[..., HUMAN, :], controls[..., HUMAN, :], scenario.dt, scenario.human
    )
    return np.stack([robot, human], axis=-2)


def collide(
    scenario: Scenario, robot: np.ndarray, human: np.ndarray, inflate: float = 0.0
) -> np.ndarray:
    """Whether the two bodies overlap, ``(...)`` bool, for robot/human states ``(..., 4)``.

    Cars are oriented rectangles (exact separating-axis test); point masses
    are discs. ``inflate`` grows every body by that many metres on each side
    (planners use it as a safety margin; outcomes and scores never do).
    """
    r, h = scenario.robot, scenario.human
    if inflate == 0.0 and r.kind == "car" and h.kind == "car":
        return geometry.boxes_overlap(
            robot[..., :2], robot[..., 2], r.length, r.width,
            human[..., :2], human[..., 2], h.length, h.width,
        )  # fmt: skip
    return separation(scenario, robot, human) < inflate


def separation(scenario: Scenario, robot: np.ndarray, human: np.ndarray) -> np.ndarray:
    """How far both bodies may grow on every side before they touch, ``(...)``.

    Negative when they overlap; ``collide(..., inflate=g)`` is ``separation < g``.
    For cars see :func:`geometry.box_separation`; for discs it is half the gap.
    """
    r, h = scenario.robot, scenario.human
    if r.kind == "car" and h.kind == "car":
        return geometry.box_separation(
            robot[..., :2], robot[..., 2], r.length, r.width,
            human[..., :2], human[..., 2], h.length, h.width,
        )  # fmt: skip
    if r.kind == "point" and h.kind == "point":
        return 0.5 * geometry.disc_distance(robot[..., :2], r.radius, human[..., :2], h.radius)
    raise NotImplementedError("contact between a car and a point mass is not modelled")


def distance(scenario: Scenario, robot: np.ndarray, human: np.ndarray) -> np.ndarray:
    """Gap ``(...)`` between the two bodies (0 for overlapping cars, negative for discs)."""
    r, h = scenario.robot, scenario.human
    if r.kind == "car" and h.kind == "car":
        return geometry.box_distance(
            robot[..., :2], robot[..., 2], r.length, r.width,
            human[..., :2], human[..., 2], h.length, h.width,
        )  # fmt: skip
    if r.kind == "point" and h.kind == "point":
        return geometry.disc_distance(robot[..., :2], r.radius, human[..., :2], h.radius)
    raise NotImplementedError("contact between a car and a point mass is not modelled")


def on_road(scenario: Scenario, agent_states: np.ndarray) -> np.ndarray:
    """Whether an agent's centre lies in the drivable region, ``(...)`` bool."""
    return geometry.inside_any(agent_states[..., :2], scenario.drivable)


@dataclass(frozen=True)
class StepEvaluation:
    """Contact and rewards of states, all shaped like the states' batch axes ``(...)``."""

    collision: np.ndarray
    human_on_road: np.ndarray
    robot_reward: np.ndarray
    human_reward: np.ndarray


def evaluate(
    scenario: Scenario,
    robot: np.ndarray,
    human: np.ndarray,
    inflate: float = 0.0,
    collision: np.ndarray | None = None,
) -> StepEvaluation:
    """Exact collision, on-road flag and both rewards for robot/human states ``(..., 4)``.

    Robot and human batch axes broadcast, so ``robot[:, None]`` against
    ``human[None, :]`` scores every robot-human pair. ``inflate`` is the
    planners' safety margin (see :func:`collide`); it is 0 for anything scored.
    A caller that already knows the contact flags passes them as ``collision``.
    """
    if collision is None:
        collision = collide(scenario, robot, human, inflate)
    human_on_road = on_road(scenario, human)
    if scenario.reward == "driving":
        r_r, r_h = rewards.driving_rewards(human[..., 3], collision, ~human_on_road)
    else:
        r_fwd = _along(dynamics.velocity(robot, scenario.robot), scenario.robot_forward)
        h_fwd = _along(dynamics.velocity(human, scenario.human), scenario.progress_axis)
        r_r, r_h = rewards.drone_rewards(r_fwd, h_fwd, collision)
    return StepEvaluation(collision, human_on_road, r_r, r_h)


def _along(vectors: np.ndarray, axis: tuple[float, float]) -> np.ndarray:
    """Component ``(...)`` of ``(..., 2)`` vectors along ``axis``.

    Written out rather than ``@`` so no BLAS kernel (whose blocking depends
    on the batch size) touches the numbers.
    """
    return vectors[..., 0] * axis[0] + vectors[..., 1] * axis[1]
