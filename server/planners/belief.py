"""The human's belief about how the robot coordinates (eq. 4), as its cited sources define it.

Eq. (4) cites Luce's choice axiom and reward-rational implicit choice (Jeon,
Milli and Dragan 2020): what the robot did is a *choice*, and its likelihood
under a hypothesis theta about the robot's reward is a choice probability,

    P(xi_R | theta) = exp(beta R_theta(xi_R)) / sum over xi' of exp(beta R_theta(xi')),

normalised per theta over what the robot could have done: its candidate
manoeuvres from the same states, against the human motion actually observed.

The hypotheses split the robot's reward r_R = r_task + r_coord (section 5):

cooperative
    r_coord is the robot's own coordination term, the one it plans with
    (``belief_coordination="robot"``, the default): under a shaped reward set
    its near term (the authors' highway and intersection robot pays 100 a
    second per metre inside 10 m of the human); under the paper's rewards eq.
    (U1)'s -10 a step of contact, contact tested as the planner tests it (the
    bodies within ``coop_radius``, the planner's 0.5 m margin on each body). A
    robot that avoids the human, and so gives way to a human who insists.
aggressive
    r_coord is -10 a step only at actual contact (``aggressive_radius`` 0):
    a robot that keeps no distance, pressing on as long as the cars do not touch.

``belief_coordination="radius"`` keeps the earlier reading under every reward
set: cooperative is "within ``coop_radius``" (1 m) against contact. Under the
authors' costs the robot keeps about 10 m from the human, so no alternative
ever came within 1 m and no window was evidence of anything.

r_task is the rest of the robot's reward in its reward set (-v_H for the
paper's driving robot, its forward speed for the drone, the shaped terms
but the near one for the authors' costs). Under it a robot that keeps away
when pressing on would have come close is evidence that it coordinates; one
that presses on, evidence that it does not.

The human judges the robot's choices over consecutive windows of the
planning look-ahead (10 planning steps, 3 s): from the state at a window's
start, the robot's actual motion over the window against its candidate
manoeuvres over the same window, all scored against the human's observed
motion. An interaction's log-likelihood is the sum over its windows.

``belief_update="literal"`` keeps the unnormalised reading,
``b <- b exp(beta R_theta(xi))`` over the whole interaction, in which the
task reward cancels between the hypotheses and giving way carries no
evidence (the README explains why this was the wrong reading).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from server.planners.candidates import ManeuverTable
from server.planners.config import PlannerConfig
from server.sim import dynamics
from server.sim.agents import HUMAN, ROBOT
from server.sim.rewards import COLLISION_ROBOT
from server.sim.scenarios.base import Scenario
from server.sim.shaped import ShapedCosts
from server.sim.tracking import track
from server.sim.world import centre_distance, separation

HYPOTHESES = ("cooperative", "aggressive")


def normalise_log(log_b: np.ndarray) -> np.ndarray:
    """Log-probabilities normalised along the last axis (log-sum-exp)."""
    top = log_b.max(axis=-1, keepdims=True)
    return log_b - (top + np.log(np.exp(log_b - top).sum(axis=-1, keepdims=True)))


def entropy(log_b: np.ndarray) -> np.ndarray:
    """Shannon entropy (nats) of normalised log-probabilities along the last axis."""
    p = np.exp(log_b)
    return -(p * np.where(p > 0, log_b, 0.0)).sum(axis=-1)


def prior(config: PlannerConfig) -> list[float]:
    """The normalised log prior (cooperative, aggressive) as plain data."""
    return normalise_log(np.log(np.asarray(config.belief_prior, dtype=float))).tolist()


def radii(config: PlannerConfig) -> np.ndarray:
    """(cooperative, aggressive) radii: a gap below r is "within r"."""
    return np.array([config.coop_radius, config.aggressive_radius])


def coordination(
    config: PlannerConfig, sep: np.ndarray, near: np.ndarray | None = None
) -> np.ndarray:
    """r_coord summed over steps under each hypothesis ``(..., 2)``, from body separations
    ``(..., T)`` and, under a shaped reward set, the robot's near term ``near`` ``(..., T)``
    (its per-step reward for keeping away, <= 0).

    ``separation`` is how far both bodies may grow on every side before they
    touch, so "the gap is below r" is ``sep < r / 2``.
    """
    within = [(sep < r / 2).sum(axis=-1) for r in radii(config)]
    out = -COLLISION_ROBOT * np.stack(within, axis=-1).astype(float)
    if near is not None and config.belief_coordination == "robot":
        out[..., 0] = near.sum(axis=-1)
    return out


def rationality(config: PlannerConfig, costs: ShapedCosts | None) -> float:
    """The human's rationality for the robot, per unit of the robot's reward as planned.

    ``belief_beta`` is per unit of the paper's scale, where coordinating is
    worth -10 a step of contact. A shaped set whose near term is the robot's
    coordination has a scale of its own: the authors' driving robot pays 100 a
    second per metre inside its radius, ten times that, so its rewards are
    read at a tenth of ``belief_beta``. Without this, one glance at a robot
    keeping 1 m further away than it might have would be worth e^100 (the
    log-likelihood ratios of a Stackelberg robot's windows reached 600 nats).
    """
    if costs is None or not costs.robot.near_weight or config.belief_coordination != "robot":
        return config.belief_beta
    return config.belief_beta * COLLISION_ROBOT / costs.robot.near_weight


def near_term(
    costs: ShapedCosts | None, config: PlannerConfig, robot: np.ndarray, human: np.ndarray
) -> np.ndarray | None:
    """The robot's per-step near term ``(...)`` under shaped ``costs`` (None without one)."""
    if costs is None or not costs.robot.near_weight or config.belief_coordination != "robot":
        return None
    return -costs.robot.near_cost(centre_distance(robot, human))


def robot_task(
    scenario: Scenario, costs: ShapedCosts | None, robot: np.ndarray, human: np.ndarray
) -> np.ndarray:
    """The robot's per-step task reward ``(...)`` (its reward without r_coord)."""
    if costs is not None:
        return costs.robot_task(robot, human, scenario.robot)
    if scenario.reward == "driving":
        return -human[..., 3]  # eq. (U1): minus the human car's speed
    v = dynamics.velocity(robot, scenario.robot)
    return v[..., 0] * scenario.robot_forward[0] + v[..., 1] * scenario.robot_forward[1]


def returns(
    model: Scenario,
    costs: ShapedCosts | None,
    config: PlannerConfig,
    robot: np.ndarray,
    human: np.ndarray,
) -> np.ndarray:
    """R_theta ``(..., 2)``: summed over steps, for robot and human states ``(..., T, 4)``."""
    task = robot_task(model, costs, robot, human).sum(axis=-1)
    near = near_term(costs, config, robot, human)
    coord = coordination(config, separation(model, robot, human), near)
    return task[..., None] + coord


def choice_loglik(values: np.ndarray, chosen: int, beta: float) -> np.ndarray:
    """log P(choice ``chosen`` | theta) ``(2,)`` among alternatives with R_theta ``(N, 2)``."""
    scaled = beta * values
    top = scaled.max(axis=0)
    return scaled[chosen] - (top + np.log(np.exp(scaled - top).sum(axis=0)))


def window_starts(samples: int, horizon: int) -> list[int]:
    """Planning-step indices at which the human's judging windows start (each >= 1 step)."""
    return list(range(0, samples - 1, horizon))


def interaction_loglik(
    model: Scenario,
    costs: ShapedCosts | None,
    config: PlannerConfig,
    table: ManeuverTable,
    states: np.ndarray,
) -> np.ndarray:
    """log P(the robot's motion | theta) over one interaction, ``(2,)`` (normalised eq. 4).

    ``model`` is the scenario at the planning step; ``states`` are the
    interaction's joint states at that step, ``(S, 2, 4)``.
    """
    states = np.asarray(states, dtype=float)
    starts = window_starts(len(states), config.horizon)
    if not starts:
        return np.zeros(2)
    k = len(table.route_idx)
    # Every window's candidates from its own start state, in one tracking call.
    idx = np.tile(table.route_idx, len(starts))
    speeds = np.tile(table.speeds, len(starts))
    origin = np.repeat(states[starts, ROBOT], k, axis=0)
    _, cand = track(model.robot, origin, table.routes, idx, speeds, config.horizon, model.dt)
    total = np.zeros(2)
    for w, p in enumerate(starts):  # a handful of windows an interaction, not a hot loop
        n = min(config.horizon, len(states) - 1 - p)
        human = states[p + 1 : p + n + 1, HUMAN]
        actual = states[p + 1 : p + n + 1, ROBOT]
        options = np.concatenate([cand[w * k : (w + 1) * k, 1 : n + 1], actual[None]])
        values = returns(model, costs, config, options, human[None])
        total += choice_loglik(values, len(options) - 1, rationality(config, costs))
    return total


def literal_loglik(
    scenario: Scenario, costs: ShapedCosts | None, config: PlannerConfig, states: np.ndarray
) -> np.ndarray:
    """The unnormalised reading: beta R_theta(xi) over the whole interaction, ``(2,)``."""
    states = np.asarray(states, dtype=float)
    robot, human = states[:, ROBOT], states[:, HUMAN]
    return rationality(config, costs) * returns(scenario, costs, config, robot, human)


def update(
    log_b: Any,
    scenario: Scenario,
    model: Scenario,
    costs: ShapedCosts | None,
    config: PlannerConfig,
    table: ManeuverTable,
    states: np.ndarray,
    stride: int,
) -> list[float]:
    """The belief after an interaction with control-rate states ``(T + 1, 2, 4)``."""
    if config.belief_update == "literal":
        gained = literal_loglik(scenario, costs, config, states)
    else:
        gained = interaction_loglik(model, costs, config, table, np.asarray(states)[::stride])
    return normalise_log(np.asarray(log_b, dtype=float) + gained).tolist()


def probabilities(memory: dict[str, Any]) -> np.ndarray:
    """The belief (cooperative, aggressive) a memory holds, as probabilities ``(2,)``."""
    return np.exp(np.asarray(memory["log_belief"], dtype=float))


def updated(judge: Any, memory: dict[str, Any], states: np.ndarray) -> list[float]:
    """``update`` of ``memory``'s belief as ``judge`` sees the interaction: the Belief
    human, or the Belief Entropy planner modelling it (both have the scenario, its
    planning-rate model, the robot's reward set ``robot_costs``, the config, the robot's
    manoeuvres and the stride)."""
    return update(
        memory["log_belief"], judge.scenario, judge.model, judge.robot_costs, judge.config,
        judge.tables.robot, states, judge.stride,
    )  # fmt: skip
