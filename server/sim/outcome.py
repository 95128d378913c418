"""What an interaction measured: lane progress, who went first, contact, reversing."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from server.sim import dynamics
from server.sim.agents import HUMAN, ROBOT
from server.sim.scenarios.base import Scenario
from server.sim.world import distance, evaluate

FIRST_NONE, FIRST_ROBOT, FIRST_HUMAN, FIRST_TIE = -1, ROBOT, HUMAN, 2
LANE_OVERLAP_M = 1.0  # on the highway the robot took the lane when its body reaches this far in
REVERSE_SPEED = 0.01  # m/s: slower than this backwards is hovering, not reversing
FIRST_LABELS = {FIRST_NONE: "none", FIRST_ROBOT: "robot", FIRST_HUMAN: "human", FIRST_TIE: "tie"}


@dataclass(frozen=True)
class Outcome:
    """Measures of ``B`` interactions, each field shaped ``(B,)``.

    ``first`` codes who went first through the conflict zone (see
    ``FIRST_LABELS``); ``robot_reversed_s`` is the time the robot moved
    backwards along its forward direction faster than ``REVERSE_SPEED`` (the
    drone study's measure).
    Returns are sums of the exact per-step rewards over the interaction.
    """

    lane_progress_m: np.ndarray
    lane_progress_px: np.ndarray
    first: np.ndarray
    collision: np.ndarray
    min_distance: np.ndarray
    robot_reversed_s: np.ndarray
    robot_return: np.ndarray
    human_return: np.ndarray

    def records(self) -> list[dict[str, Any]]:
        """One JSON-ready dict per interaction."""
        return [
            {
                "lane_progress_m": float(self.lane_progress_m[i]),
                "lane_progress_px": float(self.lane_progress_px[i]),
                "first": FIRST_LABELS[int(self.first[i])],
                "collision": bool(self.collision[i]),
                "min_distance_m": float(self.min_distance[i]),
                "robot_reversed_s": float(self.robot_reversed_s[i]),
                "robot_return": float(self.robot_return[i]),
                "human_return": float(self.human_return[i]),
            }
            for i in range(self.first.shape[0])
        ]


def points(record: dict[str, Any], dt: float) -> float:
    """A participant's points for one interaction: the human's own reward (eq. U2) summed
    in reward-seconds (progress earns; leaving the road and contact cost), one decimal."""
    return round(record["human_return"] * dt, 1)


def choice_from_first(first: str) -> str:
    """The yield / pass choice an interaction amounts to: "pass" when the human went first."""
    return "pass" if first == "human" else "yield"


def measure(scenario: Scenario, states: np.ndarray) -> Outcome:
    """Measure trajectories ``(B, T + 1, 2, 4)`` (index 0 of axis 1 the start)."""
    states = np.asarray(states, dtype=float)
    robot, human = states[..., ROBOT, :], states[..., HUMAN, :]
    axis = np.asarray(scenario.progress_axis)
    moved = human[:, -1, :2] - human[:, 0, :2]
    progress = moved[:, 0] * axis[0] + moved[:, 1] * axis[1]
    ev = evaluate(scenario, robot[:, 1:], human[:, 1:])
    if scenario.robot.kind == "car":
        robot_forward_speed = robot[:, 1:, 3]
    else:
        v = dynamics.velocity(robot[:, 1:], scenario.robot)
        robot_forward_speed = (
            v[..., 0] * scenario.robot_forward[0] + v[..., 1] * scenario.robot_forward[1]
        )
    return Outcome(
        lane_progress_m=progress,
        lane_progress_px=progress * scenario.ppm,
        first=_first_through(scenario, robot, human),
        collision=ev.collision.any(axis=-1),
        min_distance=distance(scenario, robot, human).min(axis=-1),
        robot_reversed_s=(robot_forward_speed < -REVERSE_SPEED).sum(axis=-1) * scenario.dt,
        robot_return=ev.robot_reward.sum(axis=-1),
        human_return=ev.human_reward.sum(axis=-1),
    )


def _first_through(scenario: Scenario, robot: np.ndarray, human: np.ndarray) -> np.ndarray:
    """Who took the contested space first, ``(B,)`` codes (see ``Scenario.first_rule``).

    ``"zone"``: who entered the conflict zone first. ``"lane"`` (the
    highway): the human if it ends ahead of the robot, the robot if it ends
    ahead with its body at least ``LANE_OVERLAP_M`` into the contested lane
    (it merged in front), nobody otherwise.
    """
    if scenario.conflict is None:
        return np.full(robot.shape[0], FIRST_NONE)
    if scenario.first_rule == "lane":
        axis = np.asarray(scenario.progress_axis)
        gap = human[:, -1, :2] - robot[:, -1, :2]
        human_ahead = gap[:, 0] * axis[0] + gap[:, 1] * axis[1] > 0
        merged = _in_lane(scenario, robot[:, -1, :2])
        return np.where(human_ahead, FIRST_HUMAN, np.where(merged, FIRST_ROBOT, FIRST_NONE))
    never = robot.shape[1]
    inside_r = scenario.conflict.contains(robot[..., :2])
    inside_h = scenario.conflict.contains(human[..., :2])
    t_r = np.where(inside_r.any(axis=1), inside_r.argmax(axis=1), never)
    t_h = np.where(inside_h.any(axis=1), inside_h.argmax(axis=1), never)
    first = np.where(t_r < t_h, FIRST_ROBOT, np.where(t_h < t_r, FIRST_HUMAN, FIRST_TIE))
    return np.where((t_r == never) & (t_h == never), FIRST_NONE, first)


def _in_lane(scenario: Scenario, points: np.ndarray) -> np.ndarray:
    """Whether a robot centred at ``points (B, 2)`` covers at least ``LANE_OVERLAP_M`` of the
    contested lane's width (its body reaches that far into the lane)."""
    x0, y0, x1, y1 = scenario.conflict.params
    reach = scenario.robot.width / 2 - LANE_OVERLAP_M
    across = np.array([-scenario.progress_axis[1], scenario.progress_axis[0]])
    lo, hi = sorted((float(np.dot([x0, y0], across)), float(np.dot([x1, y1], across))))
    c = points @ across
    return (c >= lo - reach) & (c <= hi + reach)
