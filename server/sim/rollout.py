"""Batched rollouts: every robot candidate against every human candidate at once.

The two agents' dynamics are decoupled (they interact only through contact
and rewards), so each candidate's trajectory is stepped once, ``K + M``
agent rollouts, and the ``K x M`` pairs are scored by broadcasting.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from server.sim import kernels
from server.sim.agents import HUMAN, ROBOT
from server.sim.scenarios.base import Scenario
from server.sim.shaped import ShapedCosts
from server.sim.world import (
    car_pairs,
    centre_distance,
    collide,
    evaluate,
    on_road,
    separation,
    step_worlds,
)


@dataclass(frozen=True)
class PairRollout:
    """Outcome of ``K`` robot x ``M`` human action sequences over ``T`` steps.

    Every field may carry leading batch axes ``...`` (several worlds scored at once).

    Attributes
    ----------
    robot_states : (..., K, T + 1, 4) robot trajectories, index 0 the start state.
    human_states : (..., M, T + 1, 4) human trajectories.
    collision : (..., K, M, T) bool, contact after each step.
    human_on_road : (..., M, T) bool.
    robot_reward, human_reward : (..., K, M, T) per-step rewards after each step.
    separation : (..., K, M, T) body separation (see ``world.separation``), when computed.
    robot_task : (..., K, M, T) under shaped costs, the robot's reward without its
        coordination (near) term, which Belief Entropy's hypotheses need.
    """

    robot_states: np.ndarray
    human_states: np.ndarray
    collision: np.ndarray
    human_on_road: np.ndarray
    robot_reward: np.ndarray
    human_reward: np.ndarray
    separation: np.ndarray | None = None
    robot_task: np.ndarray | None = None

    def robots(self, k: int) -> PairRollout:
        """The pairs of the first ``k`` robot trajectories."""

        def first(a: np.ndarray | None) -> np.ndarray | None:
            return None if a is None else a[..., :k, :, :]

        return dataclasses.replace(
            self,
            robot_states=first(self.robot_states),
            collision=first(self.collision),
            robot_reward=first(self.robot_reward),
            human_reward=first(self.human_reward),
            separation=first(self.separation),
            robot_task=first(self.robot_task),
        )

    @property
    def robot_return(self) -> np.ndarray:
        """(..., K, M) total robot reward ``R_R``."""
        return self.robot_reward.sum(axis=-1)

    @property
    def human_return(self) -> np.ndarray:
        """(..., K, M) total human reward ``R_H``."""
        return self.human_reward.sum(axis=-1)


def score_pairs(
    scenario: Scenario,
    robot: np.ndarray,
    human: np.ndarray,
    inflate: float = 0.0,
    costs: ShapedCosts | None = None,
    reach: float | None = None,
) -> PairRollout:
    """Score every pair of robot ``(..., K, T + 1, 4)`` and human ``(..., M, T + 1, 4)``
    trajectories (leading axes ``...``: worlds scored side by side, each its own pairs).

    With ``inflate > 0`` (a planner's safety margin) the pairwise body
    separation is kept on the result, so further radii cost no more geometry.
    The rewards are the paper's, or with ``costs`` a planner's shaped ones
    (see ``server.sim.shaped``); contact is found either way. With ``reach``
    (at least ``inflate``) the separation kept is exact only up to ``reach`` and a
    lower bound beyond (see ``world.separation``), which is all a caller needs
    that only tests it against radii within reach; without it, it is exact.
    """
    if reach is not None and reach < inflate:
        raise ValueError(f"reach {reach} must cover the margin {inflate}")
    r, h = robot[..., :, None, 1:, :], human[..., None, :, 1:, :]
    cars = scenario.robot.kind == scenario.human.kind == "car"
    compiled = inflate > 0 and cars and robot.shape[:-3] == human.shape[:-3] and kernels.compiled()
    if compiled:
        centre, sep = car_pairs(scenario, robot[..., 1:, :], human[..., 1:, :], reach)
    else:
        centre = centre_distance(r, h) if costs is not None or reach is not None else None
        sep = separation(scenario, r, h, reach=reach, centre=centre) if inflate > 0 else None
    collision = collide(scenario, r, h) if sep is None else sep < inflate
    if costs is None:
        ev = evaluate(scenario, r, h, collision=collision)
        r_r, r_h, human_on_road = ev.robot_reward, ev.human_reward, ev.human_on_road[..., 0, :, :]
        task = None
    else:  # the paper's rewards would go unused: only contact and the road are needed
        if compiled:
            r_r, r_h, task = costs.pair_rewards(
                robot[..., 1:, :], human[..., 1:, :], scenario.robot, scenario.human, centre
            )
        else:
            r_r, r_h, task = costs.rewards(r, h, scenario.robot, scenario.human, centre)
        human_on_road = on_road(scenario, human[..., 1:, :])
    return PairRollout(
        robot_states=robot,
        human_states=human,
        collision=collision,
        human_on_road=human_on_road,
        robot_reward=r_r,
        human_reward=r_h,
        separation=sep,
        robot_task=task,
    )


Policy = Callable[[np.ndarray, int], np.ndarray]
"""A closed-loop policy: ``(world states (B, 2, 4), step t) -> controls (B, 2)``."""


def simulate(
    scenario: Scenario, start: np.ndarray, robot: Policy, human: Policy, steps: int | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Closed-loop simulation of ``B`` worlds.

    Parameters
    ----------
    start : (B, 2, 4) joint start states.
    robot, human : policies mapping the current world states to each agent's controls.
    steps : number of steps, the scenario's interaction length by default.

    Returns
    -------
    states : (B, steps + 1, 2, 4) trajectories.
    controls : (B, steps, 2, 2) the controls applied (before clipping).
    """
    steps = scenario.steps if steps is None else steps
    start = np.asarray(start, dtype=float)
    states = np.empty((start.shape[0], steps + 1, 2, 4))
    controls = np.empty((start.shape[0], steps, 2, 2))
    states[:, 0] = start
    for t in range(steps):
        controls[:, t, ROBOT] = robot(states[:, t], t)
        controls[:, t, HUMAN] = human(states[:, t], t)
        states[:, t + 1] = step_worlds(scenario, states[:, t], controls[:, t])
    return states, controls
