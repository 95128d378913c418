"""Belief Entropy's hypotheses use the robot's own coordination, so its bonus acts; and the
authors' drone, the random radius switch."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy import stats as sps

from server import planners
from server.planners import belief
from server.planners.config import PlannerConfig
from server.sim import scenarios
from server.study.audit import audit

HIGHWAY = scenarios.get("highway")


def test_the_bonus_varies_where_the_robots_manoeuvres_keep_different_distances():
    # The robot 4 m ahead in the other lane at 3 m/s, the human behind at 2 m/s: none of the
    # robot's manoeuvres comes within 1 m of the human's response in the look-ahead, but
    # they keep different distances inside the 10 m the authors' robot pays for. Judged by
    # the robot's own coordination term they teach the human different things and the
    # bonus differs across them; judged by "within 1 m or in contact" (the earlier reading,
    # ``belief_coordination="radius"``) none teaches anything.
    state = np.array([[[65.0, 28.0, np.pi / 2, 3.0], [55.0, 24.0, np.pi / 2, 2.0]]])
    spread = {}
    for reading in ("robot", "radius"):
        planner = planners.make(
            "belief-entropy", HIGHWAY, PlannerConfig(belief_coordination=reading)
        )
        bonus = planner.bonus_at_response(state, [planner.initial_memory()])
        spread[reading] = float(bonus.max() - bonus.min())
    assert spread["robot"] > 10.0 and spread["radius"] < 1e-9


def test_the_cooperative_hypothesis_is_the_robots_near_term_under_shaped_costs():
    config = PlannerConfig()
    costs = HIGHWAY.reward_set("authors")
    t = np.arange(5)
    robot = np.column_stack([np.full(5, 62.0), 30 + t, np.full(5, np.pi / 2), np.full(5, 3.0)])
    human = np.column_stack([np.full(5, 55.0), 30 + t, np.full(5, np.pi / 2), np.full(5, 3.0)])
    near = belief.near_term(costs, config, robot, human)
    assert near == pytest.approx(np.full(5, -100.0 * (10.0 - 7.0)))
    sep = np.full(5, 1.0)  # far apart: no contact under either hypothesis
    assert belief.coordination(config, sep, near) == pytest.approx([-1500.0, 0.0])
    # The rationality is per unit of the paper's scale: a tenth for a near term of 100.
    assert belief.rationality(config, costs) == pytest.approx(config.belief_beta / 10)
    assert belief.rationality(config, None) == config.belief_beta


def test_the_audit_reports_where_each_planners_added_term_varies():
    rows = audit(["highway"], ["belief-entropy", "stackelberg"], 2, processes=1)
    be, st = rows
    assert be["bonus_varies_share"] > 0 and set(be["bonus_varies_by_phase"]) == {
        "clip", "yield", "pass"
    }  # fmt: skip
    assert be["bonus_varies_by_phase"]["pass"] > be["bonus_varies_by_phase"]["clip"]
    assert st["bonus_varies_share"] is None


def test_the_authors_drone_presses_on_three_times_in_four_and_else_is_stackelberg():
    sc = scenarios.get("drone")
    authors = planners.make("belief-entropy-authors", sc)
    stackelberg = planners.make("stackelberg", sc)
    start = sc.sample_initial(np.random.default_rng(0))
    drawn = []
    for seed in range(300):
        mem = authors.begin_interaction(None)
        plan = authors.plan(start, mem, np.random.default_rng(seed))
        drawn.append(plan.memory["pressing"])
        if seed < 20 and not plan.memory["pressing"]:
            # Holding back is the Stackelberg drone's plan from the same generator state.
            rng = np.random.default_rng(seed)
            rng.random()  # the draw
            same = stackelberg.plan(start, stackelberg.begin_interaction(None), rng)
            assert same.actions == pytest.approx(plan.actions)
    assert sps.binomtest(sum(drawn), 300, 0.75).pvalue > 0.01
    # The draw holds for the interaction, and the next interaction draws again.
    mem = authors.plan(start, authors.begin_interaction(None), np.random.default_rng(1)).memory
    again = authors.plan(start, mem, np.random.default_rng(2)).memory
    assert again["pressing"] == mem["pressing"]
    assert authors.end_interaction(again, np.zeros((2, 2, 4)))["pressing"] is None


def test_pressing_on_keeps_no_margin():
    sc = scenarios.get("drone")
    authors = planners.make("belief-entropy-authors", sc)
    assert authors.pressing_on.config.collision_margin == 0.0
    assert authors.config.collision_margin == PlannerConfig().collision_margin
    shaped = planners.make("belief-entropy-authors", HIGHWAY)
    assert shaped.pressing_on.costs.robot.near_weight == 0.0
    assert shaped.costs.robot.near_weight == 100.0
    with pytest.raises(ValueError, match="authors_press_probability"):
        dataclasses.replace(PlannerConfig(), authors_press_probability=1.5)
