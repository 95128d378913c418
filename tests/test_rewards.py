"""The paper's rewards against hand-computed cases."""

import numpy as np

from server.sim import rewards
from server.sim.scenarios import get
from server.sim.world import evaluate


def test_driving_rewards_by_hand():
    r_r, r_h = rewards.driving_rewards(
        np.array([3.0, 5.0, 0.0, -1.0]),
        np.array([True, False, False, True]),
        np.array([False, True, False, True]),
    )
    # r_R = -v_H - 10 c ; r_H = v_H - 10 off - 100 c
    np.testing.assert_array_equal(r_r, [-13.0, -5.0, 0.0, -9.0])
    np.testing.assert_array_equal(r_h, [-97.0, -5.0, 0.0, -111.0])


def test_drone_rewards_by_hand():
    r_r, r_h = rewards.drone_rewards(
        np.array([1.2, -0.5, 1.0]), np.array([0.8, 0.0, 1.5]), np.array([False, False, True])
    )
    np.testing.assert_allclose(r_r, [1.2, -0.5, -9.0])
    np.testing.assert_allclose(r_h, [0.8, 0.0, -98.5])


def test_evaluate_on_highway_states():
    sc = get("highway")
    robot = np.array([[65.0, 30.0, np.pi / 2, 1.5], [55.0, 14.0, np.pi / 2, 1.5], [65, 30, 0, 1]])
    human = np.array([[55.0, 10.0, np.pi / 2, 4.0], [55.0, 10.0, np.pi / 2, 2.0], [45, 10, 0, 3]])
    ev = evaluate(sc, robot, human)
    np.testing.assert_array_equal(ev.collision, [False, True, False])
    np.testing.assert_array_equal(ev.human_on_road, [True, True, False])
    np.testing.assert_array_equal(ev.robot_reward, [-4.0, -12.0, -3.0])
    np.testing.assert_array_equal(ev.human_reward, [4.0, -98.0, -7.0])


def test_evaluate_on_drone_states_uses_velocities_along_each_crossing():
    sc = get("drone")  # drone flies +y, person walks +x
    robot = np.array([[5.0, 2.0, 0.3, 1.2], [5.0, 4.9, 0.0, -0.5]])
    human = np.array([[2.0, 5.0, 0.8, 0.4], [5.0, 5.0, 1.0, 0.0]])
    ev = evaluate(sc, robot, human)
    np.testing.assert_array_equal(ev.collision, [False, True])
    np.testing.assert_allclose(ev.robot_reward, [1.2, -10.5])
    np.testing.assert_allclose(ev.human_reward, [0.8, -99.0])
