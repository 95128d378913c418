"""Dynamics against closed-form motion, bounds, and batch-versus-single identity."""

import numpy as np
import pytest

from server.sim import dynamics
from server.sim.agents import AgentSpec
from server.sim.fastmath import sincos
from server.sim.scenarios import get

CAR = get("highway").human  # the 0-8 m/s car (the robot's bounds differ per setting)
POINT = get("drone").robot


def test_straight_drive_under_constant_acceleration_matches_closed_form():
    heading, v0, accel, dt, steps = 0.3, 2.0, 1.5, 0.1, 30  # reaches 6.5 m/s < max_speed
    start = np.array([10.0, 20.0, heading, v0])
    states = dynamics.rollout(start, np.tile([0.0, accel], (steps, 1)), dt, CAR)
    t = dt * np.arange(steps + 1)
    travelled = v0 * t + 0.5 * accel * t**2
    np.testing.assert_allclose(states[:, 0], 10.0 + travelled * np.cos(heading), atol=1e-10)
    np.testing.assert_allclose(states[:, 1], 20.0 + travelled * np.sin(heading), atol=1e-10)
    np.testing.assert_allclose(states[:, 2], heading, atol=0)
    np.testing.assert_allclose(states[:, 3], v0 + accel * t, atol=1e-12)


def test_constant_steer_at_constant_speed_drives_the_closed_form_circle():
    steer, v, dt, steps = 0.35, 5.0, 0.1, 200
    lr = CAR.length / 2
    beta = np.arctan(np.tan(steer) * 0.5)
    radius = lr / np.sin(beta)
    omega = v * np.sin(beta) / lr
    psi0 = 0.7
    start = np.array([3.0, -4.0, psi0, v])
    states = dynamics.rollout(start, np.tile([steer, 0.0], (steps, 1)), dt, CAR)
    t = dt * np.arange(steps + 1)
    # The centre of mass moves at angle psi + beta on a circle of radius lr / sin(beta).
    centre = start[:2] + radius * np.array([-np.sin(psi0 + beta), np.cos(psi0 + beta)])
    phase = psi0 + beta + omega * t
    expected = centre + radius * np.stack([np.sin(phase), -np.cos(phase)], axis=-1)
    np.testing.assert_allclose(states[:, :2], expected, atol=1e-9)
    np.testing.assert_allclose(states[:, 2], psi0 + omega * t, atol=1e-12)
    distances = np.hypot(*(states[:, :2] - centre).T)
    np.testing.assert_allclose(distances, radius, atol=1e-9)


def test_speed_and_controls_are_clipped_to_the_car_bounds():
    start = np.array([0.0, 0.0, 0.0, CAR.max_speed - 0.1])
    states = dynamics.rollout(start, np.tile([5.0, 100.0], (5, 1)), 0.1, CAR)
    assert np.all(states[1:, 3] == CAR.max_speed)
    # Steering 5 rad is clipped to max_steer: the heading turns as under max_steer.
    ref = dynamics.rollout(start, np.tile([CAR.max_steer, CAR.max_accel], (5, 1)), 0.1, CAR)
    np.testing.assert_array_equal(states, ref)
    # Braking is clipped to min_accel (-4 m/s^2) and the speed stops at min_speed.
    stopped = dynamics.rollout(np.array([0, 0, 0, 1.0]), np.tile([0, -100.0], (5, 1)), 0.1, CAR)
    np.testing.assert_allclose(stopped[1:, 3], [0.6, 0.2, 0.0, 0.0, 0.0], atol=1e-15)


def test_sharp_turns_beyond_the_polynomial_range_are_exact():
    spec = AgentSpec("car", 2.0, 1.0, 0.0, 30.0, 1.2, -5.0, 5.0)  # a small, fast, twitchy car
    steer, v, dt = 1.2, 30.0, 0.1
    lr = spec.length / 2
    beta = np.arctan(np.tan(steer) * 0.5)
    states = dynamics.rollout(np.array([0, 0, 0, v]), np.tile([steer, 0.0], (10, 1)), dt, spec)
    radius = lr / np.sin(beta)
    centre = radius * np.array([-np.sin(beta), np.cos(beta)])
    np.testing.assert_allclose(np.hypot(*(states[:, :2] - centre).T), radius, atol=1e-9)


def test_point_mass_constant_acceleration_and_speed_bound():
    start = np.array([1.0, 2.0, 0.2, -0.1])
    accel = np.array([0.5, 0.3])
    states = dynamics.rollout(start, np.tile(accel, (10, 1)), 0.1, POINT)
    t = 0.1 * np.arange(11)
    np.testing.assert_allclose(
        states[:, :2], start[:2] + np.outer(t, start[2:]) + 0.5 * np.outer(t**2, accel), atol=1e-12
    )
    fast = dynamics.rollout(start, np.tile([50.0, 0.0], (30, 1)), 0.1, POINT)
    speeds = np.hypot(fast[:, 2], fast[:, 3])
    assert speeds.max() <= POINT.max_speed + 1e-12
    np.testing.assert_allclose(speeds[-1], POINT.max_speed)


@pytest.mark.parametrize("spec", [CAR, POINT], ids=["car", "point"])
def test_a_batch_of_worlds_equals_single_runs_bit_for_bit(spec):
    rng = np.random.default_rng(7)
    n, steps = 257, 40
    starts = np.column_stack(
        [
            rng.uniform(0, 100, n),
            rng.uniform(0, 100, n),
            rng.uniform(-4, 4, n),
            rng.uniform(0, 8, n),
        ]
    )
    controls = rng.uniform(-1, 1, (n, steps, 2)) * [0.8, 5.0]
    batch = dynamics.rollout(starts, controls, 0.1, spec)
    singles = np.stack([dynamics.rollout(starts[i], controls[i], 0.1, spec) for i in range(n)])
    np.testing.assert_array_equal(batch, singles)
    # A sub-batch of a different size and a different memory layout agrees too.
    np.testing.assert_array_equal(
        dynamics.rollout(starts[::3], controls[::3], 0.1, spec), batch[::3]
    )


def test_sincos_agrees_with_numpy_trigonometry():
    x = np.random.default_rng(3).uniform(-50, 50, 100_000)
    s, c = sincos(np.concatenate([x, [0.0, np.pi, -np.pi, np.pi / 2]]))
    np.testing.assert_allclose(s[:-4], np.sin(x), rtol=0, atol=4e-15)
    np.testing.assert_allclose(c[:-4], np.cos(x), rtol=0, atol=4e-15)
    np.testing.assert_allclose(s[-4:], [0, 0, 0, 1], atol=1e-15)
    np.testing.assert_allclose(c[-4:], [1, -1, -1, 0], atol=1e-15)
