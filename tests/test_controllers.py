"""The one pure-pursuit law against the geometry it stands for."""

import numpy as np

from server.sim.controllers import follow_route, pursue
from server.sim.scenarios import get

CAR = get("highway").human
POINT = get("drone").human


def test_a_cars_steering_puts_it_on_the_arc_through_the_target():
    rng = np.random.default_rng(3)
    states = np.column_stack(
        [rng.uniform(-5, 5, 50), rng.uniform(-5, 5, 50), rng.uniform(-np.pi, np.pi, 50),
         rng.uniform(0, 8, 50)]
    )  # fmt: skip
    bearing = states[:, 2] + rng.uniform(-0.3, 0.3, 50)  # targets ahead, well inside the lock
    dist = rng.uniform(6, 12, 50)
    target = states[:, :2] + dist[:, None] * np.column_stack([np.cos(bearing), np.sin(bearing)])
    u = pursue(states, target, 5.0, CAR)
    # The arc tangent to the heading through the target has curvature 2 sin(alpha) / d;
    # the mid-body bicycle drives curvature sin(beta) / lr with tan(beta) = tan(steer) / 2.
    alpha = np.arctan2(target[:, 1] - states[:, 1], target[:, 0] - states[:, 0]) - states[:, 2]
    driven = np.sin(np.arctan(np.tan(u[:, 0]) / 2)) / (CAR.length / 2)
    np.testing.assert_allclose(driven, 2 * np.sin(alpha) / dist, rtol=1e-9)
    np.testing.assert_allclose(u[:, 1], 2.0 * (5.0 - states[:, 3]))


def test_a_point_mass_accelerates_towards_the_velocity_aimed_at_the_target():
    states = np.array([[0.0, 0.0, 1.0, 0.0], [2.0, 2.0, 0.0, 0.0]])
    target = np.array([[3.0, 4.0], [2.0, -1.0]])
    u = pursue(states, target, 2.0, POINT, speed_gain=1.5)
    np.testing.assert_allclose(u, 1.5 * (np.array([[1.2, 1.6], [0.0, -2.0]]) - states[:, 2:]))


def test_following_a_straight_route_pursues_the_point_lookahead_metres_past_the_projection():
    route = np.array([[0.0, 0.0], [100.0, 0.0]])
    states = np.array([[10.0, 3.0, 0.2, 4.0]])
    np.testing.assert_array_equal(
        follow_route(states, route, 6.0, CAR, lookahead=8.0),
        pursue(states, np.array([[18.0, 0.0]]), 6.0, CAR),
    )
