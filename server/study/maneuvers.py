"""How a simulated online participant's car carries out "yield" or "pass".

The human car follows a route at a target speed chosen per scenario and
choice, re-evaluated every step, with a last-moment emergency brake when
contact is about to happen (as a driver would).
"""

from __future__ import annotations

import numpy as np

from server.sim import controllers, world
from server.sim.agents import HUMAN, ROBOT
from server.sim.scenarios.base import Scenario

YIELD_SPEED = {"highway": 1.0, "intersection": 0.0, "roundabout": 0.0, "drone": 0.0}
PASS_SPEED = {"highway": 8.0, "intersection": 8.0, "roundabout": 8.0, "drone": 1.8}
GO_AFTER = {"intersection": 6.0, "roundabout": 6.0, "drone": 1.5}
BRAKE_HORIZON_S = 1.0
PATIENCE_S = 3.0  # a yielding driver waits this long for the robot, then goes


def _robot_has_cleared(sc: Scenario, robot: np.ndarray) -> bool:
    """Whether the robot has passed the conflict zone (yielding humans go afterwards)."""
    if sc.conflict is None:
        return False
    x0, _, x1, y1 = sc.conflict.params
    x, y = robot[0], robot[1]
    margin = sc.robot.length / 2
    if sc.name == "intersection":
        return x > x1 + margin
    if sc.name == "roundabout":
        return y > y1 + margin or x < x0 - margin
    return y > y1 + margin  # the drone flies +y


def human_route(sc: Scenario, choice: str, state: np.ndarray) -> np.ndarray:
    """The route the human takes: on the highway, passing uses the lane the robot is not in."""
    routes = sc.routes["human"]
    if sc.name == "highway" and choice == "pass":
        robot_x = state[ROBOT, 0]
        own, other = sc.route("human", "own_lane"), sc.route("human", "other_lane")
        return other if abs(robot_x - own[0, 0]) < abs(robot_x - other[0, 0]) else own
    return sc.route("human", next(iter(routes)))


def human_control(
    sc: Scenario, choice: str, state: np.ndarray, route: np.ndarray, waited_s: float
) -> np.ndarray:
    """The human's control ``(2,)`` at joint state ``(2, 4)``, ``waited_s`` after choosing."""
    if choice == "pass":
        target = PASS_SPEED[sc.name]
    elif _robot_has_cleared(sc, state[ROBOT]) or waited_s >= PATIENCE_S:
        target = GO_AFTER.get(sc.name, YIELD_SPEED[sc.name])
    else:
        target = YIELD_SPEED[sc.name]
    u = controllers.follow_route(state[None, HUMAN], route, target, sc.human)[0]
    if _contact_ahead(sc, state):
        u = _brake(sc, state[HUMAN])
    return u


def _contact_ahead(sc: Scenario, state: np.ndarray) -> bool:
    """Would the cars touch within a second if both kept their velocities?"""
    t = np.linspace(0.1, BRAKE_HORIZON_S, 10)[:, None]
    moved = []
    for agent, spec in ((ROBOT, sc.robot), (HUMAN, sc.human)):
        s = np.repeat(state[None, agent], len(t), axis=0)
        if spec.kind == "car":
            s[:, 0] += t[:, 0] * s[:, 3] * np.cos(s[:, 2])
            s[:, 1] += t[:, 0] * s[:, 3] * np.sin(s[:, 2])
        else:
            s[:, :2] += t * s[:, 2:]
        moved.append(s)
    return bool(world.collide(sc, moved[0], moved[1], inflate=0.5).any())


def _brake(sc: Scenario, human: np.ndarray) -> np.ndarray:
    spec = sc.human
    if spec.kind == "car":
        return np.array([0.0, spec.min_accel])
    v = human[2:]
    speed = np.hypot(*v)
    return -v / max(speed, 1e-9) * spec.max_accel if speed > 1e-9 else np.zeros(2)
