"""Reward sets: the authors' shaped costs by hand, who plans with what, and what is refused."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydantic import ValidationError

from server import humans, planners
from server.humans.base import Moment
from server.planners.config import PlannerConfig
from server.planners.stackelberg import Prediction
from server.sim import scenarios
from server.sim.agents import ROBOT
from server.sim.rollout import score_pairs
from server.sim.shaped import AgentCosts, ShapedCosts
from server.study.config import StudyConfig

HIGHWAY = scenarios.get("highway")
UP = math.pi / 2


def test_each_shaped_term_by_hand():
    spec = HIGHWAY.human
    own = np.array([55.0, 20.0, UP - 0.1, 6.0])
    other = np.array([58.0, 24.0, UP, 3.0])
    d = 5.0  # centre distance: a 3-4-5 triangle
    near = AgentCosts(near_radius=10.0, near_weight=100.0)
    assert near.cost(own, other, spec, np.float64(d)) == pytest.approx(100.0 * 5.0)
    squared = AgentCosts(near_radius=7.0, near_weight=10.0, near_power=2.0)
    assert squared.cost(own, other, spec, np.float64(d)) == pytest.approx(10.0 * 4.0)
    v_up = 6.0 * math.sin(UP - 0.1)
    speed = AgentCosts(speed_axis=(0.0, 1.0), speed_weight=1.0, speed_scale=0.5)
    assert speed.cost(own, other, spec, np.float64(d)) == pytest.approx(-0.5 * v_up)
    square = AgentCosts(speed_axis=(0.0, 1.0), speed_weight=2.0, speed_power=2, speed_scale=0.5)
    assert square.cost(own, other, spec, np.float64(d)) == pytest.approx(-2.0 * (0.5 * v_up) ** 2)
    align = AgentCosts(align_weight=1.0, heading_target=UP, heading_weight=25.0)
    assert align.cost(own, other, spec, np.float64(d)) == pytest.approx(9.0 + 25.0 * 0.01)
    target = AgentCosts(target=(65.0, 120.0), target_weights=(2.5, 1.0))
    assert target.cost(own, other, spec, np.float64(d)) == pytest.approx(2.5 * 100 + 100**2)


def test_pair_scores_are_minus_the_shaped_costs_per_second_like_the_papers_rewards():
    costs = ShapedCosts(
        robot=AgentCosts(near_radius=10.0, near_weight=100.0),
        human=AgentCosts(near_radius=30.0, near_weight=1.0),
        source="by hand",
    )
    robot = np.array([[[55.0, 30.0, UP, 0.0]] * 3])  # (1, 3, 4): standing still
    human = np.array([[[55.0, 16.0, UP, 0.0], [55.0, 18.0, UP, 0.0], [55.0, 23.0, UP, 0.0]]])
    pr = score_pairs(HIGHWAY, robot, human, costs=costs)
    # Centre distances after each step: 12 m (outside the robot's 10 m), then 7 m (touching).
    np.testing.assert_allclose(pr.robot_reward[0, 0], [0.0, -100 * 3])
    np.testing.assert_allclose(pr.human_reward[0, 0], [-18.0, -23.0])
    assert pr.collision[0, 0].tolist() == [False, True]  # contact is found whatever the rewards
    paper = score_pairs(HIGHWAY, robot, human)
    np.testing.assert_allclose(paper.human_reward[0, 0], [0.0, -100.0])  # U2: still, then contact


def _plan(human: humans.SimulatedHuman, robot: np.ndarray) -> Prediction:
    return Prediction(np.zeros((human.horizon, 2)), robot, robot, "hand-built")


def test_the_robots_model_of_a_human_holds_back_where_a_simulated_human_drives_on():
    # The robot ahead in the other lane, crawling: no contact is possible in the human's lane.
    # Under the authors' costs the robot models a human who pays for every metre inside 30 m
    # of it, so its model human does not close in; a simulated human is paid its points
    # (U2), whatever the robot plans with, and drives on flat out.
    state = np.array([[65.0, 26.0, UP, 2.25], [55.0, 10.0, UP, 6.0]])
    dt = PlannerConfig().plan_dt
    h = PlannerConfig().horizon
    robot = state[ROBOT] + np.outer(np.arange(h + 1) * dt * 2.25, [0, 1, 0, 0])
    person = humans.make("stackelberg", HIGHWAY, PlannerConfig(rewards="authors"))
    rng = np.random.default_rng(0)
    free = person.respond(Moment(state, 0, _plan(person, robot)), person.initial_memory(), rng)
    assert free.label == "own_lane@8"  # U2 pays only for contact: flat out past the robot
    planner = planners.make("stackelberg", HIGHWAY, PlannerConfig(rewards="authors"))
    options = person.options(state)
    pairs = planner.score(robot[None, None], options)
    wary = options.states[int(planner.human_objective(pairs, [{}])[0, 0].argmax())]
    assert wary[-1, 1] < free.human_states[-1, 1] - 5.0
    gap = np.hypot(*(wary[:, :2] - robot[:, :2]).T)
    assert gap[-1] >= gap[0] - 1.0


def test_a_planner_plans_with_its_settings_default_set_unless_told():
    for name in scenarios.names():
        sc = scenarios.get(name)
        pl = planners.make("stackelberg", sc)
        assert pl.costs is sc.reward_set(sc.default_rewards)
        assert planners.make("stackelberg", sc, PlannerConfig(rewards="paper")).costs is None
    assert HIGHWAY.default_rewards == "authors"
    assert scenarios.get("roundabout").default_rewards == "paper"


def test_unknown_reward_sets_are_refused_where_they_are_named():
    with pytest.raises(ValueError, match="no reward set 'nope'; it has: paper, authors"):
        planners.make("stackelberg", HIGHWAY, PlannerConfig(rewards="nope"))
    with pytest.raises(ValidationError, match=r"'robots' params\.rewards: highway has no reward"):
        StudyConfig(name="x", conditions=[{"name": "robots", "params": {"rewards": "nope"}}])
    with pytest.raises(ValueError, match="rewards must be the name"):
        PlannerConfig.from_dict({"rewards": 3})


def test_reward_sets_round_trip_through_json():
    for name in scenarios.names():
        sc = scenarios.get(name)
        for key, costs in sc.reward_sets.items():
            assert ShapedCosts.from_dict(costs.to_dict()) == costs, (name, key)
