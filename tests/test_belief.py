"""The human's belief (eq. 4 with its normaliser), noisy-rational choices, and what they learn."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from server import humans, planners
from server.humans.base import Moment
from server.planners import belief
from server.planners.candidates import ManeuverTable
from server.planners.config import PlannerConfig
from server.sim import scenarios
from server.sim.agents import HUMAN

HIGHWAY = scenarios.get("highway")
PAPER = PlannerConfig(rewards="paper")
UP = math.pi / 2


def test_the_choice_likelihood_of_three_alternatives_by_hand():
    # R_theta of three things the robot could have done, under (cooperative, aggressive).
    values = np.array([[-2.0, -2.0], [-12.0, -2.0], [-2.0, -2.0]])
    got = belief.choice_loglik(values, chosen=1, beta=0.5)
    coop = math.log(math.exp(-6.0) / (math.exp(-1.0) + math.exp(-6.0) + math.exp(-1.0)))
    aggr = math.log(1 / 3)
    assert got == pytest.approx([coop, aggr])
    # The same choice made where every alternative was as bad carries no evidence.
    flat = belief.choice_loglik(np.full((3, 2), -12.0), 1, 0.5)
    assert flat[0] == pytest.approx(flat[1])


def _window(robot_x: np.ndarray, robot_y: np.ndarray, robot_v: float) -> np.ndarray:
    """11 states at the planning step: the human drives up its lane at 6 m/s from y = 10."""
    t = np.arange(11) * 0.3
    human = np.column_stack([np.full(11, 55.0), 10 + 6.0 * t, np.full(11, UP), np.full(11, 6.0)])
    robot = np.column_stack([robot_x, robot_y, np.full(11, UP), np.full(11, robot_v)])
    return np.stack([robot, human], axis=1)


def _loglik(states: np.ndarray) -> np.ndarray:
    model = dataclasses.replace(HIGHWAY, dt=PAPER.plan_dt)
    table = ManeuverTable.of(HIGHWAY, "robot")
    return belief.interaction_loglik(model, None, PAPER, table, states)


def test_giving_way_when_pressing_on_would_have_come_close_is_evidence_of_coordinating():
    # The robot just ahead in the human's lane moves over to its own lane as the human closes.
    t = np.arange(11) * 0.3
    gave_way = _window(np.minimum(56.0 + 4.0 * t, 65.0), 22.0 + 2.25 * t, 2.25)
    ll = _loglik(gave_way)
    assert ll[0] > ll[1]  # cooperative explains it better than aggressive
    # Pressing on in the lane, just clear of the human's bumper all along: not cooperative.
    t_gap = 6.0 * t  # the human closes at 6 m/s; the robot matches it 8.4 m ahead
    pressed = _window(np.full(11, 55.0), 10.0 + 8.4 + t_gap, 6.0)
    ll = _loglik(pressed)
    assert ll[1] > ll[0]


def test_a_robot_far_from_the_human_tells_nothing_about_how_it_coordinates():
    far = _window(np.full(11, 65.0), 80.0 + np.arange(11) * 0.9, 3.0)
    ll = _loglik(far)
    assert ll[0] == pytest.approx(ll[1])


def test_the_literal_update_is_eq4_without_a_normaliser():
    cfg = dataclasses.replace(PAPER, belief_update="literal", belief_beta=0.05)
    pl = planners.make("belief-entropy", HIGHWAY, cfg)
    states = np.repeat(_window(np.full(11, 65.0), 30 + np.arange(11) * 0.9, 3.0), 3, axis=0)
    mem = pl.end_interaction(pl.initial_memory(), states)
    sep_free = np.zeros(2)  # 10 m apart laterally: no step within either radius
    expected = np.log([0.5, 0.5]) + 0.05 * (-states[:, HUMAN, 3].sum() + sep_free)
    np.testing.assert_allclose(mem["log_belief"], expected - np.logaddexp(*expected))


def test_boltzmann_picks_follow_the_softmax_and_infinity_takes_the_best():
    human = humans.make("stackelberg", HIGHWAY, dataclasses.replace(PAPER, human_beta=0.2))
    values = np.array([10.0, 5.0, 0.0]) / PAPER.plan_dt  # 10, 5 and 0 points
    rng = np.random.default_rng(0)
    picks = [human.pick(values, {"gumbel": rng.gumbel(size=3)}) for _ in range(20_000)]
    freq = np.bincount(picks, minlength=3) / len(picks)
    soft = np.exp(0.2 * np.array([10.0, 5.0, 0.0]))
    np.testing.assert_allclose(freq, soft / soft.sum(), atol=0.01)
    best = humans.make("stackelberg", HIGHWAY, dataclasses.replace(PAPER, human_beta=math.inf))
    assert best.pick(values, {"gumbel": [0.0, 50.0, 0.0]}) == 0  # no noise at infinity


def test_a_human_keeps_its_lean_through_an_interaction_and_draws_anew_after():
    human = humans.make("memory", HIGHWAY, PAPER)
    start = HIGHWAY.sample_initial(np.random.default_rng(1))
    rng = np.random.default_rng(2)
    _, mem = human.act(Moment(start, 0), human.initial_memory(), rng)
    lean = mem["gumbel"]
    assert len(lean) == len(human.tables.human.labels)
    _, mem = human.act(Moment(start, 3), mem, rng)
    assert mem["gumbel"] == lean
    after = human.end_interaction(mem, np.repeat(start[None], 101, axis=0))
    assert after["gumbel"] is None


def test_the_belief_human_learns_that_a_robot_which_gave_way_coordinates():
    human = humans.make("belief", HIGHWAY, PAPER)
    t = np.arange(101) * 0.1
    robot = np.column_stack(
        [np.minimum(56.0 + 4.0 * t, 65.0), 22.0 + 2.25 * t, np.full(101, UP), np.full(101, 2.25)]
    )
    person = np.column_stack(
        [np.full(101, 55.0), 10 + 6.0 * t, np.full(101, UP), np.full(101, 6.0)]
    )
    mem = human.end_interaction(human.initial_memory(), np.stack([robot, person], axis=1))
    assert human.belief(mem)[0] > 0.5
