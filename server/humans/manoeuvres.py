"""What each online choice leads to, as a simulated human can foresee it.

A choice ("yield" or "pass") is carried out by its scripted manoeuvre
(``server.humans.scripted``), the manoeuvre the online trial runs for it. A
simulated human values a choice by the points its manoeuvre would earn: the
human's own reward of eq. (U2) in reward-seconds, the score a participant is
shown (``sim.outcome.points``), whatever reward set the robot plans with.

- ``points_against``: the manoeuvre against the robot motion the human expects,
  over the planning look-ahead (the paper's model-based humans, each with its own
  expectation of the robot);
- ``intent_points``: each manoeuvre as it is meant to go, to the end of the
  interaction. A pass with the robot out of the way (what it earns if the robot
  gives way); a yield to a robot that carries on with what it is doing (its
  nominal route at its current speed). The learners weigh these by what they
  have learned of whether the robot gives way.
"""

from __future__ import annotations

import numpy as np

from server.humans.scripted import ScriptedHuman
from server.sim import controllers, dynamics, world
from server.sim.agents import HUMAN, ROBOT
from server.sim.outcome import measure
from server.sim.rollout import score_pairs
from server.sim.scenarios.base import Scenario

AWAY = 1e4  # metres: where a robot that is out of the way is put for a pass as intended


def points_against(
    sc: Scenario, model: Scenario, state: np.ndarray, robot: np.ndarray, margin: float
) -> dict[str, float]:
    """Points of each choice's manoeuvre from joint state ``(2, 4)`` against the robot's
    expected states ``robot`` ``(H + 1, 4)`` at ``model.dt``, contact tested with ``margin``.

    ``sc`` is the setting at its control step (the manoeuvres' own), ``model`` the same
    setting at the planning step. The human is stepped at ``model.dt`` with the
    manoeuvre's control at each step, seeing the robot where it is expected then.
    """
    robot = np.asarray(robot, dtype=float)
    horizon = len(robot) - 1
    out = {}
    for choice in sc.maneuvers:
        driver = ScriptedHuman(sc, choice, state)
        human = np.empty((horizon + 1, 4))
        human[0] = state[HUMAN]
        for k in range(horizon):  # one scripted driver over a 3 s look-ahead: 10 steps
            joint = np.stack([robot[k], human[k]])
            u = driver.control(joint, k * model.dt)
            human[k + 1] = dynamics.step(human[k], u, model.dt, model.human)
        pairs = score_pairs(model, robot[None], human[None], margin, None, reach=margin)
        out[choice] = round(float(pairs.human_return[0, 0]) * model.dt, 6)
    return out


def intent_points(sc: Scenario, state: np.ndarray, t: int) -> dict[str, float]:
    """Points of each choice's manoeuvre as intended, from joint state ``(2, 4)`` at control
    step ``t`` to the end of the interaction (see the module docstring)."""
    steps = sc.steps - t
    if steps <= 0:
        return dict.fromkeys(sc.maneuvers, 0.0)
    out = {}
    for choice in sc.maneuvers:
        driver = ScriptedHuman(sc, choice, state)
        joint = np.asarray(state, dtype=float).copy()
        if choice == "pass":
            joint[ROBOT, :2] += AWAY  # the robot gives way: nothing in the human's path
            carry_on = None
        else:
            carry_on = _carrying_on(sc, joint)
        states = np.empty((steps + 1, 2, 4))
        states[0] = joint
        for k in range(steps):
            u = np.zeros((2, 2))
            if carry_on is not None:
                route, speed = carry_on
                robot = states[k, None, ROBOT]
                u[ROBOT] = controllers.follow_route(robot, route, speed, sc.robot)[0]
            u[HUMAN] = driver.control(states[k], k * sc.dt)
            states[k + 1] = world.step_worlds(sc, states[k][None], u[None])[0]
        record = measure(sc, states[None]).records()[0]
        out[choice] = round(record["human_return"] * sc.dt, 6)
    return out


def _carrying_on(sc: Scenario, state: np.ndarray) -> tuple[np.ndarray, float]:
    """The robot's nominal route and its current speed (what it is seen doing)."""
    nominal = sc.nominal.get("robot")
    route = sc.route("robot", nominal.route if nominal else None)
    speed = float(np.hypot(*dynamics.velocity(state[ROBOT], sc.robot)))
    return route, speed
