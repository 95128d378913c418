"""Simulated humans: each decision rule on hand-built cases, cloning, and the online player."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest

from server import humans
from server.humans.base import Moment
from server.humans.belief import BeliefHuman
from server.humans.cloning import FEATURES, ClonedPolicy, features, fit, shipped
from server.humans.memory import MemoryHuman, predict
from server.humans.online import Player, states_from_frames
from server.planners import belief
from server.planners.config import PlannerConfig
from server.planners.stackelberg import Prediction
from server.sim import scenarios, world
from server.study.trial import frames

HIGHWAY = scenarios.get("highway")


def straight(x: float, y: float, speed: float, steps: int, dt: float) -> np.ndarray:
    """A car driving up the road (heading pi/2) at constant speed: (steps + 1, 4)."""
    t = np.arange(steps + 1) * dt
    return np.stack(
        [np.full_like(t, x), y + speed * t, np.full_like(t, math.pi / 2), np.full_like(t, speed)],
        axis=1,
    )


def plan_of(human: humans.SimulatedHuman, robot: np.ndarray) -> Prediction:
    """A robot plan (the part a human reads): robot states at the planning step."""
    return Prediction(np.zeros((human.horizon, 2)), robot, robot, "hand-built")


def test_every_listed_human_is_registered_and_unknown_names_are_refused():
    assert humans.names() == [
        "stackelberg", "memory", "belief", "bc-first4", "bc-last4", "outcome-learner",
        "threshold-learner",
    ]  # fmt: skip
    with pytest.raises(ValueError, match="unknown simulated human 'nobody'"):
        humans.make("nobody", HIGHWAY)


def test_memory_predicts_the_mean_of_the_last_three_robot_trajectories():
    human = MemoryHuman(HIGHWAY)
    mem = human.initial_memory()
    runs = []
    for k, (x, speed) in enumerate([(65.0, 9.0), (65.0, 2.0), (63.0, 4.0), (64.0, 6.0)]):
        robot = straight(x, 20.0 + k, speed, HIGHWAY.steps, HIGHWAY.dt)
        runs.append(robot)
        states = np.stack([robot, straight(55.0, 0.0, 3.0, HIGHWAY.steps, HIGHWAY.dt)], axis=1)
        mem = human.end_interaction(mem, states)
    assert len(mem["history"]) == 3  # the oldest (speed 9) is forgotten
    now = np.array([66.0, 40.0, math.pi / 2, 1.0])
    t = 12
    got = human.expected_robot(
        Moment(np.stack([now, np.zeros(4)]), t), mem, np.random.default_rng(0)
    )
    idx = np.minimum(t + human.stride * np.arange(human.horizon + 1), HIGHWAY.steps)
    # By hand: each of the three kept runs moved speed * (idx - t) * dt up the road from step t.
    mean_speed = (2.0 + 4.0 + 6.0) / 3
    assert got[:, 1] == pytest.approx(40.0 + mean_speed * (idx - t) * HIGHWAY.dt)
    assert got[:, 0] == pytest.approx(66.0)
    assert got[1:, 3] == pytest.approx(mean_speed)
    assert got[0] == pytest.approx(now)
    # The function itself, on an uneven history: the mean of the displacements.
    hist = np.stack(runs[1:])
    assert predict(hist, now, 0, 3, 2, True)[2, 1] == pytest.approx(
        40.0 + np.mean(hist[:, 6, 1] - hist[:, 0, 1])
    )


def test_memory_without_history_expects_the_robot_to_keep_its_speed():
    human = MemoryHuman(HIGHWAY)
    robot = np.array([65.0, 30.0, math.pi / 2, 4.0])  # within the highway robot's 2.25-4.5 m/s
    now = Moment(np.stack([robot, np.zeros(4)]), 0)
    got = human.expected_robot(now, human.initial_memory(), np.random.default_rng(0))
    assert got[-1, 1] == pytest.approx(30.0 + 4.0 * human.horizon * human.config.plan_dt)


def test_belief_update_matches_eq_4_by_hand():
    # The literal (unnormalised) reading, with the earlier 5 m / 1 m hypotheses.
    literal = PlannerConfig(
        rewards="paper", belief_update="literal", coop_radius=5.0, aggressive_radius=1.0
    )
    human = BeliefHuman(HIGHWAY, literal)
    cfg = human.config
    steps = 6
    robot = straight(65.0, 20.0, 4.0, steps, HIGHWAY.dt)
    # Side by side: body edges 2 m apart (within the 5 m cooperative radius, outside the 1 m
    # aggressive one) for the first 4 states, then 10 m apart.
    human_x = np.array([59.0] * 4 + [51.0] * (steps + 1 - 4))
    person = straight(59.0, 20.0, 4.0, steps, HIGHWAY.dt)
    person[:, 0] = human_x
    states = np.stack([robot, person], axis=1)
    mem = human.end_interaction(human.initial_memory(), states)
    # R^theta = sum(-v_H) + sum r_coord^theta; -v_H is common to both hypotheses.
    task = -4.0 * (steps + 1)
    r_coop, r_aggr = task - 10.0 * 4, task
    log_b = np.log(cfg.belief_prior) + cfg.belief_beta * np.array([r_coop, r_aggr])
    expected = np.exp(log_b - np.logaddexp(*log_b))
    assert human.belief(mem) == pytest.approx(expected)
    # A second interaction multiplies in again (the belief is carried).
    mem2 = human.end_interaction(mem, states)
    log_b2 = np.log(expected) + cfg.belief_beta * np.array([r_coop, r_aggr])
    assert human.belief(mem2) == pytest.approx(np.exp(log_b2 - np.logaddexp(*log_b2)))


def _blocking(human: humans.SimulatedHuman, state: np.ndarray) -> np.ndarray:
    """A robot plan that crawls up the human's lane just ahead of it (0.5 m/s)."""
    return straight(55.0, state[0, 1], 0.5, human.horizon, human.config.plan_dt)


def _state() -> np.ndarray:
    """The robot 12 m ahead in the human's lane, slow; the human at 4 m/s."""
    return np.array([[55.0, 22.0, math.pi / 2, 0.5], [55.0, 10.0, math.pi / 2, 4.0]])


def test_the_stackelberg_human_best_responds_to_the_plan_it_is_shown():
    human = humans.make("stackelberg", HIGHWAY, PlannerConfig(rewards="paper"))
    state = _state()
    rng = np.random.default_rng(0)
    away = straight(65.0, 22.0, 0.5, human.horizon, human.config.plan_dt)  # in its own lane
    state = np.stack([away[0], state[1]])
    free = human.respond(Moment(state, 0, plan_of(human, away)), human.initial_memory(), rng)
    blocking = Moment(_state(), 0, plan_of(human, _blocking(human, _state())))
    blocked = human.respond(blocking, human.initial_memory(), rng)
    assert free.label.endswith(f"@{max(HIGHWAY.maneuver_speeds['human']):g}")  # full speed ahead
    # Blocked, it takes another manoeuvre (slower, or the other lane) that does not touch the robot.
    assert blocked.label != free.label
    robot = _blocking(human, _state())
    assert not world.collide(HIGHWAY, robot, blocked.human_states).any()
    assert world.collide(HIGHWAY, robot, free.human_states).any()
    with pytest.raises(ValueError, match="current state"):
        human.respond(Moment(state, 0, plan_of(human, away[::-1])), human.initial_memory(), rng)


def test_the_belief_human_pays_for_contact_only_as_far_as_it_believes_the_robot_aggressive():
    human = BeliefHuman(HIGHWAY, PlannerConfig(rewards="paper"))
    state = _state()
    plan = plan_of(human, _blocking(human, state))
    rng = np.random.default_rng(0)
    sure_aggressive = {**human.initial_memory(), "log_belief": [-50.0, 0.0]}
    sure_cooperative = {**human.initial_memory(), "log_belief": [0.0, -50.0]}
    cautious = human.respond(Moment(state, 0, plan), sure_aggressive, rng)
    bold = human.respond(Moment(state, 0, plan), sure_cooperative, rng)
    # Believing the robot gives way, it drives on through the robot's plan.
    assert bold.human_states[-1, 1] > cautious.human_states[-1, 1] + 5


def test_cloning_recovers_a_known_linear_policy_from_data_it_generated():
    rng = np.random.default_rng(3)
    n = 4000
    states = np.zeros((n, 2, 4))
    states[:, 1, 0] = rng.uniform(50, 70, n)
    states[:, 1, 1] = rng.uniform(0, 100, n)
    states[:, 1, 2] = math.pi / 2 + rng.normal(0, 0.1, n)
    states[:, 1, 3] = rng.uniform(0, 8, n)
    states[:, 0, :2] = states[:, 1, :2] + rng.normal(0, 8, (n, 2))
    states[:, 0, 2] = math.pi / 2
    states[:, 0, 3] = rng.uniform(0, 8, n)
    x = features(HIGHWAY, states)
    assert x.shape == (n, len(FEATURES))
    truth = rng.normal(0, 0.3, (len(FEATURES), 2))
    u = x @ truth + rng.normal(0, 0.01, (n, 2))
    learned = fit(x, u, ridge=1e-9)
    assert learned == pytest.approx(truth, abs=2e-3)
    with pytest.raises(ValueError, match="at least"):
        fit(x[:3], u[:3])


def test_the_shipped_models_are_labelled_synthetic_and_round_trip(tmp_path):
    for name in ("bc-first4", "bc-last4"):
        model = shipped(name)
        assert model.meta["synthetic"] is True and "SYNTHETIC" in model.meta["source"]
        model.save(tmp_path / "m.json")
        assert ClonedPolicy.load(tmp_path / "m.json").weights == pytest.approx(model.weights)
    (tmp_path / "bad.json").write_text('{"features": ["x"], "weights": [[1, 2]]}')
    with pytest.raises(ValueError, match="not a behavior-cloning model"):
        ClonedPolicy.load(tmp_path / "bad.json")
    with pytest.raises(ValueError, match="drives cars"):
        features(scenarios.get("drone"), np.zeros((1, 2, 4)))


def test_frames_give_back_the_states_the_player_needs():
    sc = HIGHWAY
    robot = straight(65.0, 20.0, 3.0, 30, sc.dt)
    person = straight(55.0, 5.0, 5.0, 30, sc.dt)
    states = np.stack([robot, person], axis=1)
    back = states_from_frames(sc, frames(sc, states))
    assert back == pytest.approx(states, abs=1e-3)


@pytest.mark.parametrize("name", ["stackelberg", "memory", "belief", "bc-first4", "bc-last4"])
def test_every_human_answers_the_online_choice_and_learns_what_its_rule_takes_from_the_outcome(
    name,
):
    player = Player(name)
    sc = HIGHWAY
    # Side by side, 3 m apart (lanes 7 m apart, cars 4 m wide), both at 4 m/s throughout.
    robot = straight(65.0, 8.0, 4.0, sc.clip_steps, sc.dt)
    person = straight(58.0, 8.0, 4.0, sc.clip_steps, sc.dt)
    clip = {"setting": "highway", "frames": frames(sc, np.stack([robot, person], axis=1))}
    choice = player.choose(clip, random.Random(0))
    assert choice in ("yield", "pass")
    rest = straight(65.0, robot[-1, 1], 4.0, sc.steps - sc.clip_steps, sc.dt)
    after = straight(58.0, person[-1, 1], 4.0, sc.steps - sc.clip_steps, sc.dt)
    player.observe(clip, {"frames": frames(sc, np.stack([rest, after], axis=1))})
    memory = player.memories["highway"]
    initial = humans.make(name, sc).initial_memory()
    seen = sc.steps + 1  # the clip's states and the outcome's, the shared one once
    if name == "memory":
        # It keeps the robot's path as it was seen: x = 65, y = 8 + 0.4 k, at 4 m/s.
        (path,) = np.asarray(memory["history"])
        assert path.shape == (seen, 4)
        assert path[:, 0] == pytest.approx(65.0) and path[:, 3] == pytest.approx(4.0)
        assert path[:, 1] == pytest.approx(8.0 + 0.4 * np.arange(seen), abs=1e-3)
    elif name == "belief":
        # Eq. (4) with the robot's own coordination term: the authors' highway robot pays to
        # be within 10 m of the human, and this one stayed 7 m beside it for the whole
        # interaction when manoeuvres that kept farther away were open to it: evidence that
        # it does not coordinate. The update is the simulator's own, on the states read off
        # the frames, judged by the robot's reward set (``robot_costs``).
        person = player.people["highway"]
        log_b = np.asarray(memory["log_belief"])
        assert log_b[1] > log_b[0] and np.exp(log_b).sum() == pytest.approx(1.0)
        outcome = frames(sc, np.stack([rest, after], axis=1))
        seen_states = states_from_frames(sc, clip["frames"] + outcome[1:])
        assert len(seen_states) == seen
        expected = belief.update(
            initial["log_belief"], sc, person.model, person.robot_costs, person.config,
            person.tables.robot, seen_states, person.stride,
        )  # fmt: skip
        assert log_b.tolist() == pytest.approx(expected)
    else:
        # Stackelberg best-responds to each plan; the cloned drivers are fixed policies:
        # from an outcome they learn nothing but that one more interaction happened.
        assert memory == {**initial, "interactions": 1}
    assert memory["interactions"] == 1 and memory["held"] is None
