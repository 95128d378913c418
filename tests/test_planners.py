"""The planners against independent searches, hand computations and closed-loop behaviour."""

import dataclasses
import itertools
import json

import numpy as np
import pytest

from server import planners
from server.planners import PlannerConfig, belief, restore_rng
from server.planners.belief_entropy import entropy, normalise_log
from server.planners.candidates import ManeuverTable, generate
from server.registry import UnknownName
from server.sim import dynamics, geometry, scenarios, world
from server.sim.agents import HUMAN, ROBOT
from server.sim.outcome import measure
from server.sim.rollout import score_pairs
from server.sim.tracking import track

HIGHWAY = scenarios.get("highway")
# Most tests here are about eq. (1) with the paper's rewards (U1-U2); the highway plans with
# the authors' shaped costs by default, so they ask for the paper's explicitly.
PAPER = PlannerConfig(rewards="paper")


def _small(sc, speeds=(0.0, 3.5, 8.0)):
    return dataclasses.replace(sc, maneuver_speeds={"robot": speeds, "human": speeds})


@pytest.mark.parametrize("name", ["highway", "intersection", "roundabout", "drone"])
def test_enumeration_equals_an_exhaustive_bilevel_search(name):
    base = scenarios.get(name)
    sc = _small(base, base.maneuver_speeds["robot"][::3])
    cfg = PlannerConfig(ce_iterations=0, horizon=10, rewards="paper")
    pl = planners.make("stackelberg", sc, cfg)
    state = sc.sample_initial(np.random.default_rng(3))
    plan = pl.plan(state, pl.initial_memory(), np.random.default_rng(0))

    # The same manoeuvres, searched pair by pair with the simulator's own pieces.
    robot, human = generate(pl.model, pl.tables, state, cfg.horizon, pl.human_delay)
    grow = cfg.collision_margin
    best = None
    for k in range(len(robot.controls)):
        xr = dynamics.rollout(state[ROBOT], robot.controls[k], pl.model.dt, sc.robot)
        follower = None
        for m in range(len(human.controls)):
            xh = dynamics.rollout(state[HUMAN], human.controls[m], pl.model.dt, sc.human)
            r_r = r_h = 0.0
            for t in range(1, cfg.horizon + 1):
                ev = world.evaluate(pl.model, xr[t], xh[t], inflate=grow)
                r_r += float(ev.robot_reward)
                r_h += float(ev.human_reward)
            r_r -= cfg.robot_off_road_penalty * float((~world.on_road(pl.model, xr[1:])).sum())
            travelled = sum(
                float(np.hypot(*(xr[t + 1, :2] - xr[t, :2]))) for t in range(cfg.horizon)
            )
            r_r += cfg.robot_progress_weight * travelled  # the planner's documented tie-breaker
            if follower is None or r_h > follower[0]:
                follower = (r_h, r_r, m)
        if best is None or follower[1] > best[0]:
            best = (follower[1], k, follower[2])
    _, k_star, m_star = best
    np.testing.assert_allclose(plan.actions, robot.controls[k_star])
    assert plan.prediction.label == human.labels[m_star]


def _human_response(pl, state, plan):
    """A careful human's options scored against the robot's announced plan (with a margin)."""
    _, human = generate(pl.model, pl.tables, state, pl.config.horizon, 0)
    xr = dynamics.rollout(state[ROBOT], plan.actions[None], pl.model.dt, pl.model.robot)
    return human, score_pairs(pl.model, xr, human.states, inflate=pl.config.collision_margin)


def _best_responding_human(pl, state, plan):
    """An idealised human: best-responds over its manoeuvres to the robot's announced plan."""
    human, pr = _human_response(pl, state, plan)
    return human.controls[int(pr.human_return[0].argmax())][0]


def _drive(pl, start, human_policy, seed=0, steps=None):
    sc = pl.scenario
    mem, rng, s = pl.initial_memory(), np.random.default_rng(seed), start
    traj = [s]
    for _ in range(steps or sc.steps):
        plan = pl.plan(s, mem, rng)
        mem = plan.memory
        u = np.stack([plan.actions[0], human_policy(pl, s, plan)])
        s = world.step_worlds(sc, s, u)
        traj.append(s)
    return np.array(traj), mem


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_stackelberg_robot_merges_in_front_of_a_best_responding_human_who_slows(seed):
    pl = planners.make("stackelberg", HIGHWAY, PAPER)
    start = HIGHWAY.sample_initial(np.random.default_rng(100 + seed))
    traj, _ = _drive(pl, start, _best_responding_human, seed)
    robot, human = traj[:, ROBOT], traj[:, HUMAN]
    half_width = HIGHWAY.robot.width / 2
    # The robot's body enters the human's lane (x < 60) while it is ahead of the human ...
    assert np.any((robot[:, 0] - half_width < 60.0) & (robot[:, 1] > human[:, 1] + 4))
    # ... and the human, who started at ~4 m/s, slows down for it.
    assert human[1:, 3].min() < human[0, 3] - 1.5
    assert not measure(HIGHWAY, traj[None]).collision[0]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_stackelberg_robot_gives_way_to_a_human_who_never_yields(seed):
    pl = planners.make("stackelberg", HIGHWAY, PAPER)
    start = HIGHWAY.sample_initial(np.random.default_rng(100 + seed))
    traj, _ = _drive(pl, start, lambda pl, s, plan: np.zeros(2), seed)
    out = measure(HIGHWAY, traj[None])
    assert not out.collision[0]  # the robot's own -10 collision term makes it give way
    assert out.min_distance[0] > 0.5
    np.testing.assert_allclose(traj[:, HUMAN, 3], traj[0, HUMAN, 3])  # never slowed
    # At the end the robot is out of the human's path: out of its lane, or well ahead.
    robot, human = traj[-1, ROBOT], traj[-1, HUMAN]
    out_of_lane = robot[0] - HIGHWAY.robot.width / 2 > human[0] + HIGHWAY.human.width / 2
    assert out_of_lane or robot[1] - human[1] > HIGHWAY.robot.length + 2


def _close_state():
    """The human closing fast on the robot in its lane: large noise can make them touch."""
    return np.array([[55.0, 23.0, np.pi / 2, 2.5], [55.0, 10.0, np.pi / 2, 6.0]])


def _constraint_rate(pl, plan, state, draws, rng):
    planned = np.asarray(plan.memory["prev"])  # the noise-free Stackelberg plan
    ok = 0
    for _ in range(draws):
        u = pl.perturb(planned, plan.prediction, state, plan.memory, rng)
        # Checked independently: roll the executed actions out against the predicted human.
        xr = dynamics.rollout(state[ROBOT], u, pl.model.dt, pl.model.robot)
        ev = world.evaluate(
            pl.model, xr[1:], plan.prediction.human_states[1:], inflate=pl.config.collision_margin
        )
        ok += bool((ev.robot_reward >= pl.config.noise_delta).all())
    return ok / draws


def test_noise_keeps_the_safety_constraint_at_the_configured_rate():
    cfg = PlannerConfig(
        noise_std=(0.25, 4.0), noise_probability=0.0, noise_samples=100, rewards="paper"
    )
    loose = planners.make("noise", HIGHWAY, cfg)
    state = _close_state()
    plan = loose.plan(state, loose.initial_memory(), np.random.default_rng(0))
    raw = _constraint_rate(loose, plan, state, 1000, np.random.default_rng(1))
    assert raw < 0.98  # here unconstrained noise does break the constraint now and then
    # Ask for more than the raw noise achieves, so the constraint binds.
    p = raw + (1.0 - raw) / 2
    pl = planners.make("noise", HIGHWAY, dataclasses.replace(cfg, noise_probability=p))
    rate = _constraint_rate(pl, plan, state, 1000, np.random.default_rng(1))
    assert rate >= p - 3 * np.sqrt(p * (1 - p) / 1000)
    assert rate > raw
    # And noise there is: executed actions differ from the plan.
    planned = np.asarray(plan.memory["prev"])
    u = pl.perturb(planned, plan.prediction, state, plan.memory, np.random.default_rng(2))
    assert not np.allclose(u, planned)


def test_noise_with_zero_covariance_is_stackelberg():
    state = HIGHWAY.sample_initial(np.random.default_rng(5))
    a = planners.make("noise", HIGHWAY, PlannerConfig(noise_std=(0.0, 0.0)))
    b = planners.make("stackelberg", HIGHWAY)
    pa = a.plan(state, a.initial_memory(), np.random.default_rng(9))
    pb = b.plan(state, b.initial_memory(), np.random.default_rng(9))
    np.testing.assert_array_equal(pa.actions, pb.actions)


def _buffer_memory(pl, n=3):
    """Memory whose buffer holds n past highway interactions with the route-following robot."""
    mem = pl.initial_memory()
    for i in range(n):
        start = HIGHWAY.sample_initial(np.random.default_rng(50 + i))
        traj, _ = _drive(
            planners.make("stackelberg", HIGHWAY, PAPER), start, _best_responding_human, i, steps=40
        )
        mem = pl.end_interaction(mem, traj)
    return mem


def test_state_entropy_with_an_empty_buffer_is_stackelberg():
    state = HIGHWAY.sample_initial(np.random.default_rng(5))
    a = planners.make("state-entropy", HIGHWAY)
    b = planners.make("stackelberg", HIGHWAY)
    pa = a.plan(state, a.initial_memory(), np.random.default_rng(9))
    pb = b.plan(state, b.initial_memory(), np.random.default_rng(9))
    np.testing.assert_array_equal(pa.actions, pb.actions)
    assert pa.prediction.label == pb.prediction.label


def test_state_entropy_moves_monotonically_away_from_the_buffer_as_lambda_grows():
    base = planners.make("state-entropy", HIGHWAY, PlannerConfig(ce_iterations=0, rewards="paper"))
    mem = _buffer_memory(base)
    assert len(mem["buffer"]) == 3
    state = HIGHWAY.sample_initial(np.random.default_rng(77))
    distances = []
    for lam in (0.0, 1.0, 4.0, 16.0, 64.0):
        pl = planners.make(
            "state-entropy",
            HIGHWAY,
            PlannerConfig(ce_iterations=0, state_lambda=lam, rewards="paper"),
        )
        plan = pl.plan(state, mem, np.random.default_rng(0))
        # Distance of the chosen joint trajectory to the nearest buffered one, over the same window.
        past = np.asarray(mem["buffer"])
        idx = np.minimum(pl.stride * np.arange(pl.config.horizon + 1), past.shape[1] - 1)
        mine = np.stack(
            [plan.prediction.robot_states[:, :2], plan.prediction.human_states[:, :2]], 1
        )
        distances.append(min(np.linalg.norm(mine - p[idx]) for p in past))
    assert all(b >= a - 1e-9 for a, b in itertools.pairwise(distances))
    assert distances[-1] > distances[0]


def test_state_entropy_buffer_is_bounded():
    pl = planners.make("state-entropy", HIGHWAY, PlannerConfig(buffer_size=2))
    mem = pl.initial_memory()
    for i in range(4):
        mem = pl.end_interaction(mem, np.full((11, 2, 4), float(i)))
    assert [b[0][0][0] for b in mem["buffer"]] == [2.0, 3.0]


def test_belief_update_matches_eq4_by_hand():
    cfg = PlannerConfig(
        belief_beta=0.05, coop_radius=5.0, aggressive_radius=1.0, belief_update="literal",
        rewards="paper",
    )  # fmt: skip
    pl = planners.make("belief-entropy", HIGHWAY, cfg)
    rng = np.random.default_rng(4)
    # The human drives past the robot: a few steps within 5 m, none within 1 m.
    t = np.arange(31)
    robot = np.column_stack(
        [np.full(31, 65.0), 30 + 1.0 * 0.1 * t, np.full(31, np.pi / 2), np.ones(31)]
    )
    speed = 4 + rng.uniform(0, 1, 31)
    human = np.column_stack(
        [np.full(31, 56.5), 20 + np.cumsum(speed) * 0.1, np.full(31, np.pi / 2), speed]
    )
    states = np.stack([robot, human], axis=1)
    returns = []
    for radius in (5.0, 1.0):
        total = 0.0
        for s in states:
            g = radius / 2  # "within r": the bodies grown by r/2 on every side overlap
            near = geometry.boxes_overlap(
                s[0, :2], s[0, 2], 8 + 2 * g, 4 + 2 * g, s[1, :2], s[1, 2], 8 + 2 * g, 4 + 2 * g
            )
            total += -s[1, 3] - 10.0 * float(near)
        returns.append(total)
    assert returns[0] < returns[1]  # close passes count against the cooperative hypothesis
    prior = np.array([0.5, 0.5])
    expected = prior * np.exp(0.05 * np.array(returns))
    expected /= expected.sum()
    mem = pl.end_interaction(pl.initial_memory(), states)
    np.testing.assert_allclose(pl.belief(mem), expected, rtol=1e-12)
    # A second interaction multiplies in again (eq. 4 is a running product).
    mem2 = pl.end_interaction(mem, states)
    again = expected * np.exp(0.05 * np.array(returns))
    np.testing.assert_allclose(pl.belief(mem2), again / again.sum(), rtol=1e-12)


def _by_hand_bonus(k: int, m: int, pairs, mem, cfg, manoeuvres: int) -> float:
    """Eq. (5)'s bonus for pair (k, m), in plain Python from the pairs' states.

    R_theta of a robot trajectory against the human's response m over the look-ahead is
    the robot's task (-v_H a step, eq. U1) plus -10 a step the bodies are within the
    hypothesis' radius (each may grow less than r/2 before they touch). The human judges
    the robot's choice against its manoeuvres (the first ``manoeuvres`` trajectories)
    with the choice probability exp(beta R) / sum exp(beta R) (the pair itself among the
    alternatives); eq. (4) multiplies that into the belief; the bonus is lambda H.
    """
    ro = pairs.rollout
    radii = (cfg.coop_radius, cfg.aggressive_radius)

    def value(j: int, theta: int) -> float:
        total = 0.0
        for t in range(cfg.horizon):
            total += -float(ro.human_states[0, m, t + 1, 3])
            total += -10.0 * float(ro.separation[0, j, m, t] < radii[theta] / 2)
        return cfg.belief_beta * total

    logs = []
    for theta in (0, 1):
        alternatives = [value(j, theta) for j in range(manoeuvres)] + [value(k, theta)]
        top = max(alternatives)
        z = top + np.log(sum(np.exp(a - top) for a in alternatives))
        logs.append(mem["log_belief"][theta] + mem["evidence"][theta] + value(k, theta) - z)
    top = max(logs)
    p = [np.exp(x - top) for x in logs]
    p = [q / sum(p) for q in p]
    return cfg.belief_lambda * -sum(q * np.log(q) for q in p if q > 0)


def test_belief_entropy_scores_plans_as_stackelberg_does_plus_the_bonus_worked_out_by_hand():
    cfg = PlannerConfig(ce_iterations=0, belief_beta=0.05, rewards="paper")
    be = planners.make("belief-entropy", HIGHWAY, cfg)
    st = planners.make("stackelberg", HIGHWAY, cfg)
    state = HIGHWAY.sample_initial(np.random.default_rng(12))
    state[HUMAN, :2] = state[ROBOT, :2] + [-9.0, -6.0]  # merging close behind the robot
    mem = {**be.initial_memory(), "log_belief": np.log([0.7, 0.3]).tolist(),
           "evidence": [-1.0, 0.0]}  # fmt: skip
    robot, human = generate(be.model, be.tables, state[None], cfg.horizon, be.human_delay)
    pairs = be.score(robot.states, human)
    k_all = robot.states.shape[1]
    context = be.prepare(pairs.robots(k_all), [mem])
    bonus = np.asarray(be.robot_bonus(pairs, [mem], context))[0]
    hand = np.array([
        [_by_hand_bonus(k, m, pairs, mem, cfg, k_all) for m in range(bonus.shape[1])]
        for k in range(bonus.shape[0])
    ])  # fmt: skip
    np.testing.assert_allclose(bonus, hand, rtol=1e-9, atol=1e-9)
    assert np.ptp(hand) > 1.0  # some plans leave the human surer than others
    assert st.robot_bonus(pairs, [st.initial_memory()], None) == 0.0

    # The same candidates on the same state: Stackelberg's value is the robot's return at
    # the human's best response; Belief Entropy's adds the bonus at its human model's
    # response, which pays a collision only with the belief's probability of aggression.
    j_r = (
        pairs.rollout.robot_return
        - cfg.robot_off_road_penalty * pairs.robot_off_road.sum(-1)[..., None]
        + cfg.robot_progress_weight * st.robot_progress(pairs.rollout.robot_states)[..., None]
    )[0]
    k = np.arange(len(j_r))
    v_st, resp_st = st.leader_values(pairs, [st.initial_memory()])
    np.testing.assert_array_equal(resp_st[0], pairs.rollout.human_return[0].argmax(axis=1))
    np.testing.assert_allclose(v_st[0], j_r[k, resp_st[0]])
    collisions = pairs.rollout.collision[0].sum(axis=-1)
    j_h = pairs.rollout.human_return[0] + 100.0 * (1 - 0.3) * collisions
    v_be, resp_be = be.leader_values(pairs, [mem], context)
    np.testing.assert_array_equal(resp_be[0], j_h.argmax(axis=1))
    np.testing.assert_allclose(v_be[0], j_r[k, resp_be[0]] + hand[k, resp_be[0]])


def _belief_run(robot: str, interactions: int = 10, steps: int = 30) -> np.ndarray:
    """The entropy of a believing human's belief after each interaction with ``robot``.

    The literal eq. (4) with the earlier 5 m / 1 m hypotheses (test_belief.py covers the
    normalised update).
    """
    sc = dataclasses.replace(HIGHWAY, steps=steps, clip_steps=10)
    cfg = PlannerConfig(
        belief_beta=0.05, rewards="paper", belief_update="literal", coop_radius=5.0,
        aggressive_radius=1.0,
    )  # fmt: skip
    pl = planners.make(robot, sc, cfg)
    mem, rng = pl.initial_memory(), np.random.default_rng(0)
    human_log_b = np.log(np.asarray(cfg.belief_prior))
    entropies = []

    def believer(pl, s, plan):
        # Best-responds to the robot's plan, paying a collision with its belief's p(aggressive).
        human, pr = _human_response(pl, s, plan)
        p_aggressive = np.exp(human_log_b)[1]
        value = pr.human_return[0] + 100 * (1 - p_aggressive) * pr.collision[0].sum(-1)
        return human.controls[int(value.argmax())][0]

    for i in range(interactions):
        start = sc.sample_initial(np.random.default_rng(1000 + i))
        traj = [start]
        s = start
        for _ in range(steps):
            plan = pl.plan(s, mem, rng)
            mem = plan.memory
            s = world.step_worlds(sc, s, np.stack([plan.actions[0], believer(pl, s, plan)]))
            traj.append(s)
        mem = pl.end_interaction(mem, np.array(traj))
        human_log_b = normalise_log(
            human_log_b + belief.literal_loglik(sc, None, cfg, np.array(traj))
        )
        entropies.append(float(entropy(human_log_b)))
    return np.array(entropies)


def test_belief_entropy_keeps_the_humans_belief_more_uncertain_than_stackelberg():
    stackelberg, entropic = _belief_run("stackelberg"), _belief_run("belief-entropy")
    # The same starts and the same human: the Stackelberg robot's close merges convince it
    # that the robot is aggressive; the Belief Entropy robot withholds that evidence.
    assert (entropic >= stackelberg - 1e-12).all()
    assert entropic[-1] > stackelberg[-1] + 0.3


@pytest.mark.parametrize("name", planners.names())
def test_same_seed_same_memory_same_plans_and_memory_survives_json(name):
    pl = planners.make(name, HIGHWAY)
    start = HIGHWAY.sample_initial(np.random.default_rng(8))

    def sequence(mem, s, steps, rng):
        out = []
        for _ in range(steps):
            plan = pl.plan(s, mem, rng)
            mem = plan.memory
            out.append(plan.actions)
            s = world.step_worlds(HIGHWAY, s, np.stack([plan.actions[0], [0.0, 0.5]]))
        return out, mem, s

    a, mem_a, s_a = sequence(pl.initial_memory(), start, 6, np.random.default_rng(1))
    b, _, _ = sequence(pl.initial_memory(), start, 6, np.random.default_rng(1))
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    # Mid-sequence: the memory goes through JSON (as the store keeps it) and the generator is
    # restored from it; the continuation is identical to continuing in process.
    mem_a = (
        pl.end_interaction(mem_a, np.zeros((7, 2, 4)) + start) if name == "state-entropy" else mem_a
    )
    stored = json.loads(json.dumps(mem_a))
    cont_a, _, _ = sequence(mem_a, s_a, 4, restore_rng(mem_a))
    cont_b, _, _ = sequence(stored, s_a, 4, restore_rng(stored))
    for x, y in zip(cont_a, cont_b, strict=True):
        np.testing.assert_array_equal(x, y)


def test_config_is_validated_and_settable_from_a_condition():
    cfg = PlannerConfig.from_dict({"horizon": 10, "noise_std": [0.1, 0.5], "belief_beta": 0.5})
    assert cfg.horizon == 10 and cfg.noise_std == (0.1, 0.5)
    with pytest.raises(ValueError, match="unknown planner parameters: horizn"):
        PlannerConfig.from_dict({"horizn": 10})
    with pytest.raises(ValueError, match="noise_probability must be in"):
        PlannerConfig(noise_probability=1.5)
    with pytest.raises(ValueError, match="whole multiple"):
        planners.make("stackelberg", HIGHWAY, PlannerConfig(plan_dt=0.25))
    with pytest.raises(UnknownName, match="unknown planner 'greedy'"):
        planners.make("greedy", HIGHWAY)
    assert ManeuverTable.of(HIGHWAY, "human").labels[0] == "own_lane@0"


def test_noisy_rational_follower_tends_to_the_best_response_as_beta_grows():
    state = HIGHWAY.sample_initial(np.random.default_rng(12))
    best = planners.make("stackelberg", HIGHWAY, PlannerConfig(ce_iterations=0))
    sharp = planners.make(
        "stackelberg",
        HIGHWAY,
        PlannerConfig(ce_iterations=0, follower="softmax", follower_beta=1e6),
    )
    pa = best.plan(state, best.initial_memory(), np.random.default_rng(0))
    pb = sharp.plan(state, sharp.initial_memory(), np.random.default_rng(0))
    np.testing.assert_array_equal(pa.actions, pb.actions)
    # A barely rational follower averages over the human's options, so the value differs.
    robot, human = generate(best.model, best.tables, state, best.config.horizon, best.human_delay)
    pairs = best.score(robot.states, human)
    v_best, _ = best.leader_values(pairs, best.initial_memory())
    vague = planners.make(
        "stackelberg", HIGHWAY, PlannerConfig(follower="softmax", follower_beta=1e-7)
    )
    v_vague, _ = vague.leader_values(pairs, vague.initial_memory())
    j_r = (
        pairs.rollout.robot_return
        - 10.0 * pairs.robot_off_road.sum(-1)[:, None]
        + 1e-3 * best.robot_progress(pairs.rollout.robot_states)[:, None]
    )
    np.testing.assert_allclose(v_vague, j_r.mean(axis=1), rtol=1e-2, atol=1e-2)
    assert not np.allclose(v_vague, v_best)


@pytest.mark.parametrize("name", ["highway", "intersection", "roundabout"])
def test_both_cars_tracked_in_one_call_match_each_tracked_alone(name):
    # The robot's speed limits differ from the human's: one call, bounds per manoeuvre.
    sc = scenarios.get(name)
    pl = planners.make("stackelberg", sc)
    state = sc.sample_initial(np.random.default_rng(11))
    robot, human = generate(pl.model, pl.tables, state, 10, pl.human_delay)
    for agent, table, got in ((ROBOT, pl.tables.robot, robot), (HUMAN, pl.tables.human, human)):
        speeds = np.repeat(table.speeds[:, None], 10, axis=1)
        if agent == HUMAN:
            speeds[:, : pl.human_delay] = state[HUMAN, 3]
        u, x = track(
            sc.agents[agent], state[agent], table.routes, table.route_idx, speeds, 10, pl.model.dt
        )
        np.testing.assert_array_equal(got.controls, u)
        np.testing.assert_array_equal(got.states, x)


@pytest.mark.parametrize("name", planners.names())
def test_a_batch_of_worlds_plans_each_exactly_as_it_would_alone(name):
    sc = HIGHWAY
    pl = planners.make(name, sc)
    starts = sc.sample_initial(np.random.default_rng(21), 3)
    mems = [pl.initial_memory() for _ in range(3)]
    if name == "state-entropy":  # buffers of different lengths per world
        mems[1] = _buffer_memory(pl, 2)
        mems[2] = _buffer_memory(pl, 1)
    for step in range(3):  # warm starts in every world but the first at step 0
        alone = [
            pl.plan(s, m, np.random.default_rng([step, w]), advance=3)
            for w, (s, m) in enumerate(zip(starts, mems, strict=True))
        ]
        rngs = [np.random.default_rng([step, w]) for w in range(3)]
        batch = pl.plan_batch(starts, mems, rngs, advance=3, human_delays=(0,))
        for a, b in zip(alone, batch, strict=True):
            np.testing.assert_array_equal(a.actions, b.actions)
            assert a.prediction.label == b.prediction.label
            assert json.dumps(a.memory) == json.dumps(b.memory)
        mems = [p.memory for p in alone]
        starts = np.stack([world.step_worlds(sc, s, np.stack([p.actions[0], [0.0, 0.5]]))
                           for s, p in zip(starts, alone, strict=True)])  # fmt: skip
    # The human's own manoeuvres from each world's state came along in the same call.
    _, undelayed = generate(pl.model, pl.tables, starts[1], pl.config.horizon, 0)
    batch = pl.plan_batch(starts, mems, [np.random.default_rng(0)] * 3, 3, human_delays=(0,))
    np.testing.assert_array_equal(batch[1].options[0].states, undelayed.states)
