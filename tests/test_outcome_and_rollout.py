"""Measured outcomes on constructed trajectories; batched pair rollouts and closed loops."""

import dataclasses

import numpy as np

from server.sim import controllers, dynamics, scenarios
from server.sim.agents import HUMAN, ROBOT
from server.sim.outcome import FIRST_HUMAN, FIRST_NONE, FIRST_ROBOT, measure
from server.sim.rollout import PairRollout, score_pairs, simulate
from server.sim.scenarios.base import Scenario
from server.sim.world import evaluate, step_worlds


def rollout_pairs(
    scenario: Scenario, start: np.ndarray, robot_controls: np.ndarray, human_controls: np.ndarray
) -> PairRollout:
    """Every robot x human pair of action sequences rolled out from one start and scored.

    Parameters
    ----------
    start : (2, 4) joint start state.
    robot_controls : (K, T, 2) robot action sequences.
    human_controls : (M, T, 2) human action sequences.
    """
    start = np.asarray(start, dtype=float)
    robot = dynamics.rollout(start[ROBOT], robot_controls, scenario.dt, scenario.robot)
    human = dynamics.rollout(start[HUMAN], human_controls, scenario.dt, scenario.human)
    return score_pairs(scenario, robot, human)


def _straight(start, velocity, steps, dt=0.1):
    """(steps + 1, 4) states of a car moving with constant velocity along its heading."""
    t = dt * np.arange(steps + 1)
    x = start[0] + velocity * t * np.cos(start[2])
    y = start[1] + velocity * t * np.sin(start[2])
    return np.column_stack([x, y, np.full_like(t, start[2]), np.full_like(t, velocity)])


def test_highway_outcome_progress_first_and_gap():
    sc = scenarios.get("highway")
    up = np.pi / 2
    robot = _straight([65.0, 30.0, up], 1.5, 100)  # ends at y = 45
    human = _straight([55.0, 10.0, up], 4.0, 100)  # ends at y = 50: ahead
    out = measure(sc, np.stack([robot, human], axis=1)[None])
    np.testing.assert_allclose(out.lane_progress_m, [40.0])
    np.testing.assert_allclose(out.lane_progress_px, [200.0])
    assert out.first[0] == FIRST_HUMAN
    assert not out.collision[0]
    np.testing.assert_allclose(
        out.min_distance, [6.0]
    )  # side by side, lanes 10 m apart, cars 4 m wide
    np.testing.assert_allclose(out.human_return, [4.0 * 100])
    np.testing.assert_allclose(out.robot_return, [-4.0 * 100])


def test_on_the_highway_the_robot_went_first_only_by_merging_in_front():
    sc = scenarios.get("highway")
    up = np.pi / 2
    human = _straight([55.0, 10.0, up], 3.0, 100)  # ends at y = 40, in its lane
    ahead_own_lane = _straight([65.0, 30.0, up], 3.0, 100)
    merged = ahead_own_lane.copy()
    merged[:, 0] = np.linspace(65.0, 58.5, 101)  # its body reaches 1.5 m into x < 60
    barely = ahead_own_lane.copy()
    barely[:, 0] = np.linspace(65.0, 61.5, 101)  # 0.5 m in: not taken
    passed = _straight([55.0, 10.0, up], 6.0, 100)  # ends at y = 70, ahead of the robot (60)
    trajs = np.stack(
        [np.stack(p, 1) for p in [(ahead_own_lane, human), (merged, human), (barely, human),
                                  (merged, passed)]]
    )  # fmt: skip
    out = measure(sc, trajs)
    assert out.first.tolist() == [FIRST_NONE, FIRST_ROBOT, FIRST_NONE, FIRST_HUMAN]


def test_intersection_first_entry_decides_who_went_first():
    sc = scenarios.get("intersection")
    # The conflict zone is where the lanes in use cross: x 60..70 by y 50..60.
    robot = _straight([50.0, 55.0, 0.0], 5.0, 40)  # enters x >= 60 after 2 s
    human = _straight([65.0, 40.0, np.pi / 2], 4.0, 40)  # enters y >= 50 after 2.5 s
    late = _straight([65.0, 20.0, np.pi / 2], 1.0, 40)  # never enters
    trajs = np.stack(
        [
            np.stack([robot, human], 1),
            np.stack([late * [1, 1, 0, 1], late], 1),
            np.stack([robot, late], 1),
        ]
    )
    out = measure(sc, trajs)
    assert out.first.tolist() == [FIRST_ROBOT, FIRST_NONE, FIRST_ROBOT]


def test_drone_reverse_time_and_collision():
    sc = scenarios.get("drone")
    steps = 20
    robot = np.zeros((steps + 1, 4))
    robot[:, 0], robot[:, 1] = 5.0, np.linspace(3.0, 4.0, steps + 1)
    robot[:, 3] = 0.5
    robot[5:12, 3] = -0.3  # 7 steps backing up
    human = np.zeros((steps + 1, 4))
    human[:, 0], human[:, 1], human[:, 2] = np.linspace(2.0, 5.0, steps + 1), 4.2, 1.5
    out = measure(sc, np.stack([robot, human], axis=1)[None])
    np.testing.assert_allclose(out.robot_reversed_s, [0.7])
    assert out.collision[0]  # they meet at (5, 4)
    np.testing.assert_allclose(out.lane_progress_m, [3.0])


def test_drone_first_through_the_crossing_is_whoever_entered_its_zone_first():
    sc = scenarios.get("drone")
    x0, y0, x1, y1 = sc.conflict.params
    t = np.arange(31)

    def person(enters: int) -> np.ndarray:
        """Walking +x through the zone's middle, 0.1 m a step: 5 cm inside at step ``enters``."""
        s = np.zeros((31, 4))
        s[:, 0], s[:, 1], s[:, 2] = x0 + 0.05 + 0.1 * (t - enters), (y0 + y1) / 2, 1.0
        return s

    def drone(enters: int) -> np.ndarray:
        s = np.zeros((31, 4))
        s[:, 0], s[:, 1], s[:, 3] = (x0 + x1) / 2, y0 + 0.05 + 0.1 * (t - enters), 1.0
        return s

    # By hand: one step before its entry step each is 5 cm short of the zone's edge.
    cases = [(drone(10), person(14)), (drone(20), person(14)), (drone(14), person(14)),
             (drone(99), person(99))]  # fmt: skip
    out = measure(sc, np.stack([np.stack(c, axis=1) for c in cases]))
    assert [r["first"] for r in out.records()] == ["robot", "human", "tie", "none"]


def test_pair_rollout_scores_every_pair_like_single_rollouts():
    sc = scenarios.get("highway")
    rng = np.random.default_rng(5)
    start = sc.sample_initial(rng)
    u_r = rng.uniform(-1, 1, (6, 25, 2)) * [0.5, 3]
    u_h = rng.uniform(-1, 1, (5, 25, 2)) * [0.5, 3]
    pr = rollout_pairs(sc, start, u_r, u_h)
    assert pr.robot_states.shape == (6, 26, 4) and pr.human_states.shape == (5, 26, 4)
    assert pr.collision.shape == pr.robot_reward.shape == (6, 5, 25)
    for k in range(6):
        for m in range(5):
            single = rollout_pairs(sc, start, u_r[k : k + 1], u_h[m : m + 1])
            np.testing.assert_array_equal(single.robot_reward[0, 0], pr.robot_reward[k, m])
            np.testing.assert_array_equal(single.human_reward[0, 0], pr.human_reward[k, m])
            np.testing.assert_array_equal(single.collision[0, 0], pr.collision[k, m])
    ev = evaluate(sc, pr.robot_states[2, 1:], pr.human_states[3, 1:])
    np.testing.assert_array_equal(ev.human_reward, pr.human_reward[2, 3])
    np.testing.assert_array_equal(pr.robot_return, pr.robot_reward.sum(-1))


def test_pair_rollout_finds_collisions_between_converging_candidates():
    # Two cars alike (the highway robot itself cannot stop: its lowest speed is 2.25 m/s).
    base = scenarios.get("highway")
    sc = dataclasses.replace(base, agents=(base.human, base.human))
    # The robot points across the road towards the human's lane; the human drives up it.
    start = np.array([[65.0, 30.0, np.pi, 2.0], [55.0, 10.0, np.pi / 2, 4.0]])
    brake = np.tile([0.0, -4.0], (1, 60, 1))  # stops within half a metre
    cross = np.zeros((1, 60, 2))  # keeps 2 m/s into the other lane
    cruise = np.zeros((1, 60, 2))
    pr = rollout_pairs(sc, start, np.concatenate([brake, cross]), cruise)
    assert not pr.collision[0, 0].any()
    assert pr.collision[1, 0].any()
    assert pr.robot_return[1, 0] < pr.robot_return[0, 0]  # the crash costs the robot 10 a step
    assert pr.human_return[1, 0] < pr.human_return[0, 0] - 100


def test_same_seed_same_rollouts():
    sc = scenarios.get("roundabout")

    def run(seed):
        rng = np.random.default_rng(seed)
        start = sc.sample_initial(rng)
        pr = rollout_pairs(sc, start, rng.normal(size=(4, 30, 2)), rng.normal(size=(3, 30, 2)))
        return pr.robot_states, pr.human_states, pr.robot_reward

    for a, b in zip(run(9), run(9), strict=True):
        np.testing.assert_array_equal(a, b)


def test_closed_loop_simulation_steps_like_step_worlds_and_follows_routes():
    sc = scenarios.get("intersection")
    start = sc.sample_initial(np.random.default_rng(2), 3)
    route_r, route_h = sc.route("robot"), sc.route("human")

    def robot(states, t):
        return controllers.follow_route(states[:, ROBOT], route_r, 4.0, sc.robot)

    def human(states, t):
        return controllers.follow_route(states[:, HUMAN], route_h, 4.0, sc.human)

    states, controls = simulate(sc, start, robot, human, steps=50)
    assert states.shape == (3, 51, 2, 4) and controls.shape == (3, 50, 2, 2)
    np.testing.assert_array_equal(states[:, 7], step_worlds(sc, states[:, 6], controls[:, 6]))
    # Pure pursuit keeps both cars in their lanes and brings them to the target speed.
    np.testing.assert_allclose(states[:, -1, ROBOT, 1], 55.0, atol=0.5)
    np.testing.assert_allclose(states[:, -1, HUMAN, 0], 65.0, atol=0.5)
    np.testing.assert_allclose(states[:, -1, :, 3], 4.0, atol=0.05)
    np.testing.assert_array_equal(
        dynamics.rollout(start[:, HUMAN], controls[:, :, HUMAN], sc.dt, sc.human),
        states[:, :, HUMAN],
    )


def test_route_follower_drives_round_the_roundabout():
    sc = scenarios.get("roundabout")
    start = sc.sample_initial(np.random.default_rng(4), 2)
    route = sc.route("human")

    def human(states, t):
        return controllers.follow_route(states[:, HUMAN], route, 6.0, sc.human)

    def robot(states, t):
        return np.zeros((states.shape[0], 2)) + [0.0, -4.0]  # waits at its entry

    states, _ = simulate(sc, start, robot, human, steps=200)
    path = states[:, :, HUMAN, :2]
    radius = np.hypot(path[..., 0] - 60, path[..., 1] - 60)
    ring = (path[..., 1] > 30) & (path[..., 1] < 90)
    np.testing.assert_allclose(radius[ring], 30.0, atol=2.5)  # follows the ring's middle
    assert np.all(path[:, -1, 1] > 100)  # and leaves by the north exit
