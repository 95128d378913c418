"""People who learn from outcomes: paid in points, choosing by what a choice leads to,
their updates worked out by hand, and the population they are drawn from."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy import stats as sps

from server import humans
from server.humans import learners
from server.humans.experiment import start_state
from server.humans.manoeuvres import points_against
from server.humans.population import Person, Population, load
from server.planners.config import PlannerConfig
from server.sim import dynamics, scenarios
from server.sim.agents import HUMAN, ROBOT
from server.sim.rollout import score_pairs

HIGHWAY = scenarios.get("highway")
DRONE = scenarios.get("drone")
UP = math.pi / 2
PERSON = Person(m0=0.6, kappa=2.0, beta=0.1, recency=0.5, loss=-100.0, spread=0.25)


def straight(x: float, y: float, speed: float, steps: int, dt: float) -> np.ndarray:
    """A car driving up the road at constant speed: (steps + 1, 4)."""
    t = np.arange(steps + 1) * dt
    return np.column_stack(
        [np.full_like(t, x), y + speed * t, np.full_like(t, UP), np.full_like(t, speed)]
    )


# -- paid in points ----------------------------------------------------------------------
def test_a_simulated_human_values_driving_on_above_stopping_at_the_highway_start():
    # Start 1 at t = 0 (the case). The human values its manoeuvres by U2, the
    # points shown; the authors' shaped set, which the robot plans with, charges a metre-
    # second inside 30 m of the robot and so reverses the order (-9.5 stopping against
    # -25.4 driving on, in the numbers).
    human = humans.make("stackelberg", HIGHWAY)
    state = start_state(0, 1)
    plan = human.plan_seen(state, None, np.random.default_rng(0))
    options = human.options(state)
    mine = score_pairs(human.model, plan[None], options.states, 0.5, human.costs, reach=0.5)
    theirs = score_pairs(human.model, plan[None], options.states, 0.5, human.robot_costs, reach=0.5)
    on, stop = options.labels.index("own_lane@8"), options.labels.index("own_lane@0")
    points = human.value(mine, human.initial_memory()) * human.model.dt
    assert human.costs is None and human.robot_costs is HIGHWAY.reward_set("authors")
    assert points[on] > points[stop] + 10
    shaped = theirs.human_return[0]
    assert shaped[on] < shaped[stop]


def test_the_online_choice_goes_with_the_points_each_choice_leads_to():
    # A choice is worth what its manoeuvre earns against the robot the human expects. The
    # robot far up the other lane: passing pays (8 m/s against yielding's 6). The robot
    # just ahead, cutting across into the lane a pass would take: passing means contact.
    human = humans.make("stackelberg", HIGHWAY, PlannerConfig(human_beta=math.inf))
    me = np.array([55.0, 10.0, UP, 6.0])
    for robot_now, better in (
        ([65.0, 90.0, UP, 4.5], "pass"),
        ([57.0, 22.0, UP - 0.5, 4.0], "yield"),
    ):
        r0 = np.asarray(robot_now)
        robot = dynamics.rollout(r0, np.zeros((human.horizon, 2)), human.model.dt, HIGHWAY.robot)
        values = points_against(HIGHWAY, human.model, np.stack([r0, me]), robot, 0.5)
        assert max(values, key=values.__getitem__) == better
    # A noiseless human takes the better of what it expects each choice to lead to; a noisy
    # one takes each in proportion to exp(beta * points).
    state = start_state(0, 4)
    rng = np.random.default_rng(0)
    values = human.choice_values(state, human.initial_memory(), rng, HIGHWAY.clip_steps)
    got, _ = human.choose(state, human.initial_memory(), rng, HIGHWAY.clip_steps)
    assert got == max(values, key=values.__getitem__)
    noisy = humans.make("memory", HIGHWAY, PlannerConfig(human_beta=0.05))
    mem = noisy.initial_memory()
    values = noisy.choice_values(state, mem, rng, 0)
    p_pass = 1 / (1 + math.exp(-0.05 * (values["pass"] - values["yield"])))
    picks = [noisy.choose(state, mem, np.random.default_rng(k), 0)[0] for k in range(400)]
    assert sps.binomtest(picks.count("pass"), 400, p_pass).pvalue > 0.01


def test_the_learners_choice_probability_is_the_logistic_of_expected_points_by_hand():
    human = humans.make("outcome-learner", HIGHWAY, person=PERSON)
    state = start_state(0, 1)
    memory = {**human.initial_memory(), "gave_way": 3.0, "held_on": 1.0}
    intent = learners.intent_points(HIGHWAY, state, HIGHWAY.clip_steps)
    m = (2.0 * 0.6 + 3.0) / (2.0 + 4.0)
    advantage = m * intent["pass"] + (1 - m) * -100.0 - intent["yield"]
    assert human.pass_probability(memory, state, HIGHWAY.clip_steps) == pytest.approx(
        1 / (1 + math.exp(-0.1 * advantage))
    )
    # A person sure the robot gives way passes when passing earns more, and one sure it
    # does not yields: the choice follows what each choice leads to.
    sure = {**memory, "gave_way": 1e6, "held_on": 0.0}
    never = {**memory, "gave_way": 0.0, "held_on": 1e6}
    assert intent["pass"] > intent["yield"] + 10
    assert human.pass_probability(sure, state, 30) > 0.5 > human.pass_probability(never, state, 30)


# -- what they learn, by hand ------------------------------------------------------------
def _outcome(human_ends_ahead: bool) -> np.ndarray:
    """A highway interaction: the human in the left lane, passing the robot or not."""
    sc = HIGHWAY
    robot = straight(65.0, 30.0, 3.0, sc.steps, sc.dt)
    person = straight(55.0, 10.0, 6.0 if human_ends_ahead else 1.0, sc.steps, sc.dt)
    return np.stack([robot, person], axis=1)


def test_the_outcome_learners_beta_update_worked_out_by_hand():
    human = humans.make("outcome-learner", HIGHWAY, person=PERSON)
    mem = human.initial_memory()
    assert learners.gave_way(HIGHWAY, _outcome(True))
    assert not learners.gave_way(HIGHWAY, _outcome(False))
    # A pass that worked, a yield (it tests nothing), a pass the robot did not let through.
    for choice, ahead in (("pass", True), ("yield", True), ("pass", False)):
        mem = human.end_interaction({**mem, "chose": choice}, _outcome(ahead))
    # recency 0.5: a = (0 * .5 + 1) then unchanged then 1 * .5 + 0; b = 0, 0, 0 * .5 + 1.
    assert (mem["gave_way"], mem["held_on"]) == (0.5, 1.0)
    assert human.belief(mem, _outcome(True)[0]) == pytest.approx((2 * 0.6 + 0.5) / (2 + 1.5))
    assert len(mem["earned"]) == 3 and mem["chose"] is None


def test_the_threshold_learners_posterior_worked_out_by_hand():
    human = humans.make("threshold-learner", DRONE, person=PERSON)
    grid = human.grid
    mem = {**human.initial_memory(), "radii": [[learners.GAVE_WAY, 1.9], [learners.HELD_ON, 1.4]]}
    spread = PERSON.spread
    # Prior: N(mu, spread^2 / kappa), mu such that P(r_i >= r_need) = m0 for the nominal need.
    s = spread / math.sqrt(PERSON.kappa)
    mu = human.r_prior + math.hypot(s, spread) * sps.norm.ppf(PERSON.m0)
    prior = sps.norm.logpdf(grid, mu, s)
    # The newer observation (held on down to 1.4 m) counts fully, the older (gave way at
    # 1.9 m) at recency 0.5.
    post = prior + 0.5 * sps.norm.logpdf(1.9, grid, spread) + sps.norm.logcdf((1.4 - grid) / spread)
    w = np.exp(post - post.max())
    w /= w.sum()
    state = np.array([[5.0, 3.0, 0.0, 1.2], [3.0, 5.0, 1.0, 0.0]])
    need = learners.needed_radius(DRONE, state[ROBOT])
    assert need == pytest.approx(
        0.5 * (math.hypot(0.7, 0.7) + math.hypot(0.6, 0.6)) + 1.2**2 / (2 * 2.0)
    )
    expected = float((w * sps.norm.sf(need, grid, spread)).sum())
    assert human.belief(mem, state) == pytest.approx(expected, rel=1e-9)


def test_a_robot_that_varies_its_radius_leaves_the_threshold_learner_less_sure():
    human = humans.make("threshold-learner", DRONE, person=PERSON)
    steady = [[learners.GAVE_WAY, 1.9]] * 8
    switching = [[learners.GAVE_WAY, 1.9], [learners.HELD_ON, 1.3]] * 4

    def sd(radii: list[list[float]]) -> float:
        post = human.log_posterior({**human.initial_memory(), "radii": radii})[0]
        w = np.exp(post - post.max())
        w /= w.sum()
        mean = (w * human.grid).sum()
        return float(np.sqrt((w * (human.grid - mean) ** 2).sum()))

    assert sd(switching) > sd(steady)


def test_the_threshold_learner_reads_where_the_drone_gave_way():
    sc = DRONE
    t = np.arange(sc.steps + 1) * sc.dt
    person = np.column_stack([0.9 + 1.0 * t, np.full_like(t, 5.0), np.ones_like(t), 0 * t])
    drone = np.column_stack([np.full_like(t, 5.0), 0.7 + 1.2 * t, 0 * t, np.full_like(t, 1.2)])
    backs = 25  # the drone backs off from step 25 on
    drone[backs:, 3] = -0.5
    drone[backs:, 1] = drone[backs - 1, 1] - 0.05 * np.arange(1, sc.steps + 2 - backs)
    kind, d = learners.radius_observation(sc, np.stack([drone, person], axis=1), 20)
    assert kind == learners.GAVE_WAY
    assert d == pytest.approx(math.hypot(*(drone[backs, :2] - person[backs, :2])))
    held = np.stack(
        [
            np.column_stack([np.full_like(t, 5.0), 0.7 + 1.2 * t, 0 * t, np.full_like(t, 1.2)]),
            person,
        ],
        axis=1,
    )
    kind, d = learners.radius_observation(sc, held, 20)
    inside = sc.conflict.contains(held[20:, ROBOT, :2]).argmax() + 20
    gaps = np.hypot(*(held[20:inside, ROBOT, :2] - held[20:inside, HUMAN, :2]).T)
    assert kind == learners.HELD_ON and d == pytest.approx(gaps.min())


def test_the_threshold_learner_refuses_the_roads_with_the_reason():
    with pytest.raises(ValueError, match="yield radius decides a pass"):
        humans.make("threshold-learner", HIGHWAY)


def test_a_learner_drives_its_nominal_route_then_carries_out_its_choice():
    from server.humans.experiment import run_pair

    (x,) = run_pair("stackelberg", "outcome-learner", 1, 0, setting="intersection")
    mem = x.human_memory
    assert mem["person"] == load().typical().to_dict()
    assert set(mem) >= {"gave_way", "held_on", "person"}


# -- the population ------------------------------------------------------------------------
def test_population_draws_follow_their_distributions():
    pop = Population.model_validate(
        {
            "parameters": {
                "m0": {"kind": "beta", "mean": 0.3, "concentration": 8},
                "kappa": {"kind": "lognormal", "median": 2.0, "sigma": 0.7},
                "beta": {"kind": "uniform", "low": 0.05, "high": 0.2},
                "recency": {"kind": "fixed", "value": 0.9},
                "loss": {"kind": "fixed", "value": -50},
                "spread": {"kind": "lognormal", "median": 0.25, "sigma": 0.1},
            }
        }
    )
    people = pop.draw(np.random.default_rng(0), 4000)
    col = {k: np.array([getattr(p, k) for p in people]) for k in ("m0", "kappa", "beta")}
    assert sps.kstest(col["m0"], sps.beta(0.3 * 8, 0.7 * 8).cdf).pvalue > 0.01
    assert sps.kstest(col["kappa"], sps.lognorm(0.7, scale=2.0).cdf).pvalue > 0.01
    assert sps.kstest(col["beta"], sps.uniform(0.05, 0.15).cdf).pvalue > 0.01
    assert {p.recency for p in people} == {0.9} and {p.loss for p in people} == {-50.0}
    # The same seed draws the same people; each person is one draw of every parameter.
    again = pop.draw(np.random.default_rng(0), 4000)
    assert again == people and len({p.m0 for p in people}) == 4000
    assert pop.typical() == Person(0.3, 2.0, 0.125, 0.9, -50.0, 0.25)


def test_the_shipped_population_names_the_command_that_made_it():
    pop = load()
    assert pop.made_by.get("command", "").startswith("influence calibrate")
    assert set(pop.posterior) == {"m0.mean", "m0.concentration", "kappa.median", "beta.median"}
    assert len(pop.posterior_draws()) == len(pop.posterior["m0.mean"]) >= 100


def test_a_bad_population_file_is_refused_with_what_is_wrong(tmp_path):
    good = json.loads(load().model_dump_json())
    cases = {
        "missing.json": None,
        "not-json.json": "{",
        "unknown.json": {
            **good,
            "parameters": {**good["parameters"], "mood": good["parameters"]["loss"]},
        },
        "incomplete.json": {
            **good,
            "parameters": {k: v for k, v in good["parameters"].items() if k != "beta"},
        },
        "bad-beta.json": {
            **good,
            "parameters": {
                **good["parameters"],
                "m0": {"kind": "beta", "mean": 1.5, "concentration": 2},
            },
        },
    }
    messages = {
        "missing.json": "cannot read the population file",
        "not-json.json": "is not JSON",
        "unknown.json": "unknown: mood",
        "incomplete.json": "missing: beta",
        "bad-beta.json": "mean must be in",
    }
    for name, content in cases.items():
        path = tmp_path / name
        if content is not None:
            path.write_text(content if isinstance(content, str) else json.dumps(content))
        with pytest.raises(ValueError, match=messages[name]):
            load(path)


def test_only_population_types_take_a_person():
    assert humans.takes_person("outcome-learner") and not humans.takes_person("memory")
    with pytest.raises(ValueError, match="not drawn from a population"):
        humans.make("memory", HIGHWAY, person=PERSON)
