"""People who learn from what happens to them: whether the robot gives way if they insist.

Both learners meet the robot as an online participant does. They watch the
start of the interaction, driving (or walking) their nominal route as the
clip shows it; at the clip's end they choose "yield" or "pass"; they carry
the choice out with its scripted manoeuvre, the one the online trial runs
(``server.humans.scripted``); afterwards they learn from what they saw
happen. So the same person drives in the simulator (``influence simulate``)
and answers online (``influence bots``), with the same numbers.

What they know without learning is what each manoeuvre earns as intended
(``manoeuvres.intent_points``: a pass with the robot out of the way, a yield
behind a robot that carries on; the road is in view). What they learn is m,
their probability that the robot gives way to a human who insists. They are
paid their points, and choose by a logistic (two-way softmax) rule on the
points they expect::

    V_pass  = m * I_pass + (1 - m) * loss        V_yield = I_yield
    P(pass) = 1 / (1 + exp(-beta * (V_pass - V_yield)))

``outcome-learner``
    m is the mean of Beta(kappa m0 + A, kappa (1 - m0) + B), A and B the passes
    in which the robot gave way (the human went first, no contact) and those
    in which it did not, each earlier one weighted down by ``recency`` at each
    new pass. Only a pass tests the robot: after a yield the learner cannot
    know what insisting would have done, so it learns nothing about m.
``threshold-learner``
    Bayesian over the robot's yield radius r: the robot gives way once the
    human is within r_i of it, r_i ~ N(r, spread^2) at each crossing. It sees
    where the robot began to give way (it slowed below half its speed at the
    choice, or backed off, before reaching the conflict zone: an observation
    r_i = d, the distance then), or that it held on down to distance d
    (r_i < d, censored). A pass works if the robot gives way at or beyond
    r_need, the contact distance plus the robot's stopping distance at the
    choice, so m = P(r_i >= r_need). The prior is N(mu, spread^2 / kappa):
    kappa pseudo-crossings, centred so that the prior m is m0. A robot that
    varies its radius from crossing to crossing widens this posterior; nothing
    else about it is built in. It needs a setting where giving way is slowing
    or backing off before a conflict zone as its radius says, which is the drone
    crossing (``has_radius`` says why not the roads).

The rules are written once, vectorised over people (``pass_probability``,
``outcome_counts``, ``radius_*``): the classes apply them to one person, and
``server.study.bank`` to whole simulated studies at once.
"""

from __future__ import annotations

import numpy as np
from scipy.special import expit, log_ndtr, ndtr, ndtri

from server.humans import population
from server.humans.base import Memory, Moment, SimulatedHuman
from server.humans.manoeuvres import intent_points
from server.humans.population import Person
from server.humans.scripted import ScriptedHuman
from server.planners.config import PlannerConfig
from server.sim import controllers, dynamics
from server.sim.agents import HUMAN, ROBOT
from server.sim.outcome import REVERSE_SPEED, measure
from server.sim.outcome import points as points_of
from server.sim.scenarios.base import Scenario
from server.sim.world import centre_distance

GIVE_WAY_FRACTION = 0.5  # the robot gave way when it slowed below this share of its speed
RADIUS_STEP = 0.02  # metres between the threshold learner's radius hypotheses
HELD_ON, GAVE_WAY = 0, 1  # kinds of a radius observation


# -- the rules, vectorised over people --------------------------------------------------
def pass_probability(
    m: np.ndarray,
    intent_yield: np.ndarray,
    intent_pass: np.ndarray,
    beta: np.ndarray,
    loss: np.ndarray,
) -> np.ndarray:
    """P(pass) ``(...)``: the logistic of ``beta`` times the expected points of passing
    (``m`` of the intent, else ``loss``) over those of yielding."""
    m = np.asarray(m, dtype=float)
    advantage = m * intent_pass + (1.0 - m) * loss - intent_yield
    return expit(np.asarray(beta, dtype=float) * advantage)


def outcome_counts(
    gave_way: np.ndarray,
    held_on: np.ndarray,
    tested: np.ndarray,
    worked: np.ndarray,
    recency: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """The (gave way, held on) evidence ``(...)`` after an interaction: where the person
    passed (``tested``), earlier evidence times ``recency`` plus this outcome (``worked``:
    the robot gave way); elsewhere unchanged."""
    tested = np.asarray(tested, dtype=bool)
    worked = np.asarray(worked, dtype=float)
    a = np.where(tested, recency * gave_way + worked, gave_way)
    b = np.where(tested, recency * held_on + (1.0 - worked), held_on)
    return a, b


def outcome_belief(
    m0: np.ndarray, kappa: np.ndarray, gave_way: np.ndarray, held_on: np.ndarray
) -> np.ndarray:
    """m ``(...)``: the mean of Beta(kappa m0 + gave_way, kappa (1 - m0) + held_on)."""
    return (kappa * m0 + gave_way) / (kappa + gave_way + held_on)


def radius_prior(
    grid: np.ndarray, r_need: float, m0: np.ndarray, kappa: np.ndarray, spread: np.ndarray
) -> np.ndarray:
    """Log prior ``(N, G)`` over the mean radius on ``grid`` ``(G,)`` for people ``(N,)``:
    N(mu, spread^2 / kappa), with mu such that P(r_i >= r_need) = m0 under it."""
    m0, kappa, spread = (np.atleast_1d(np.asarray(v, dtype=float)) for v in (m0, kappa, spread))
    s = spread / np.sqrt(kappa)
    mu = r_need + np.sqrt(s * s + spread * spread) * ndtri(m0)
    z = (grid[None, :] - mu[:, None]) / s[:, None]
    return -0.5 * z * z


def radius_loglik(
    grid: np.ndarray, kind: np.ndarray, distance: np.ndarray, spread: np.ndarray
) -> np.ndarray:
    """Log-likelihood ``(N, G)`` of one observation per person ``(N,)`` for each mean radius:
    ``GAVE_WAY`` at ``distance``: the N(r, spread^2) density there; ``HELD_ON`` down to
    ``distance``: P(r_i < distance). NaN distances (nothing seen) add nothing."""
    kind, distance, spread = (
        np.atleast_1d(np.asarray(v, dtype=float)) for v in (kind, distance, spread)
    )
    z = (distance[:, None] - grid[None, :]) / spread[:, None]
    out = np.where(kind[:, None] == GAVE_WAY, -0.5 * z * z, log_ndtr(z))
    return np.where(np.isnan(distance)[:, None], 0.0, out)


def radius_belief(
    log_post: np.ndarray, grid: np.ndarray, r_need: np.ndarray, spread: np.ndarray
) -> np.ndarray:
    """m ``(N,)``: P(r_i >= r_need) under the (unnormalised) log posterior ``(N, G)``."""
    w = np.exp(log_post - log_post.max(axis=1, keepdims=True))
    w /= w.sum(axis=1, keepdims=True)
    r_need, spread = np.atleast_1d(r_need), np.atleast_1d(spread)
    return (w * ndtr((grid[None, :] - r_need[:, None]) / spread[:, None])).sum(axis=1)


# -- what a learner reads off an interaction ----------------------------------------------
def gave_way(sc: Scenario, states: np.ndarray) -> bool:
    """Whether the robot let the human through: the human went first, and no contact."""
    record = measure(sc, np.asarray(states, dtype=float)[None]).records()[0]
    return record["first"] == "human" and not record["collision"]


def forward_speed(sc: Scenario, robot: np.ndarray) -> np.ndarray:
    """The robot's signed speed along its way ``(...)`` (its heading; the drone's crossing)."""
    if sc.robot.kind == "car":
        return robot[..., 3]
    v = dynamics.velocity(robot, sc.robot)
    return v[..., 0] * sc.robot_forward[0] + v[..., 1] * sc.robot_forward[1]


def needed_radius(sc: Scenario, robot: np.ndarray) -> float:
    """How far away the robot must begin to give way for a pass to go through: the bodies'
    half-diagonals (they touch no nearer) plus its stopping distance at ``robot`` ``(4,)``."""
    contact = 0.5 * (
        np.hypot(sc.robot.length, sc.robot.width) + np.hypot(sc.human.length, sc.human.width)
    )
    decel = -sc.robot.min_accel if sc.robot.kind == "car" else sc.robot.max_accel
    v = abs(float(forward_speed(sc, np.asarray(robot, dtype=float))))
    return float(contact + v * v / (2.0 * decel))


def radius_observation(sc: Scenario, states: np.ndarray, t: int) -> tuple[int, float]:
    """(kind, distance) of the robot's yield radius seen in ``states`` ``(T + 1, 2, 4)`` from
    the choice at step ``t`` until the robot reached the conflict zone; (HELD_ON, nan) when
    there was nothing to see (it was there already)."""
    states = np.asarray(states, dtype=float)
    robot, human = states[t:, ROBOT], states[t:, HUMAN]
    inside = sc.conflict.contains(robot[:, :2]) if sc.conflict is not None else np.zeros(0)
    end = int(inside.argmax()) if inside.any() else len(robot)
    if end == 0:
        return HELD_ON, float("nan")
    speed = forward_speed(sc, robot[:end])
    slowed = (speed < GIVE_WAY_FRACTION * max(speed[0], 0.0)) | (speed < -REVERSE_SPEED)
    d = centre_distance(robot[:end], human[:end])
    if slowed.any():
        return GAVE_WAY, float(d[int(slowed.argmax())])
    return HELD_ON, float(d.min())


def has_radius(sc: Scenario) -> bool:
    """Whether a yield radius decides a pass in ``sc``: a robot on foot's footing (a point
    mass crossing the human's path at a conflict zone, the drone).

    On the highway the robot gives way by completing its merge (it never slows
    for a passing driver); at the junctions passes worked whenever the robot
    began to give way 11-17 m away, below the cars' contact distance plus
    stopping distance (17 m), because their paths cross rather than meet: in
    neither does a radius tell a driver whether insisting works."""
    return sc.robot.kind == "point" and sc.conflict is not None and sc.first_rule == "zone"


def radius_grid(sc: Scenario) -> np.ndarray:
    """The mean radii the threshold learner considers ``(G,)``: 0 to three times what a
    pass at the robot's top speed needs."""
    top = np.zeros(4)
    if sc.robot.kind == "car":
        top[3] = sc.robot.max_speed
    else:
        top[2:] = sc.robot.max_speed * np.asarray(sc.robot_forward)
    return np.arange(0.0, 3.0 * needed_radius(sc, top) + RADIUS_STEP / 2, RADIUS_STEP)


def nominal_radius(sc: Scenario) -> float:
    """``needed_radius`` at the robot's nominal speed (what the prior is centred by)."""
    nominal = sc.nominal.get("robot")
    speed = nominal.speed if nominal is not None and nominal.speed is not None else None
    if speed is None:
        speed = 0.5 * (sc.start_low[ROBOT][3] + sc.start_high[ROBOT][3])
    robot = np.zeros(4)
    if sc.robot.kind == "car":
        robot[3] = speed
    else:
        robot[2:] = speed * np.asarray(sc.robot_forward)
    return needed_radius(sc, robot)


# -- the two learners --------------------------------------------------------------------
class OutcomeLearner(SimulatedHuman):
    """Learns from its passes whether the robot gives way (see the module docstring)."""

    name = "outcome-learner"

    def __init__(
        self, scenario: Scenario, config: PlannerConfig | None = None, person: Person | None = None
    ) -> None:
        super().__init__(scenario, config)
        self.person = person if person is not None else population.load().typical()
        self.decide_at = scenario.clip_steps

    def initial_memory(self) -> Memory:
        return {
            **super().initial_memory(),
            "person": self.person.to_dict(),
            "gave_way": 0.0,
            "held_on": 0.0,
            "chose": None,
            "at": None,
            "cruise": None,
            "earned": [],
        }

    # -- what it believes and chooses ------------------------------------------------
    def belief(self, memory: Memory, state: np.ndarray) -> float:
        """m: its probability that the robot gives way if it insists, at joint ``state``."""
        p = self.person
        return float(outcome_belief(p.m0, p.kappa, memory["gave_way"], memory["held_on"]))

    def pass_probability(self, memory: Memory, state: np.ndarray, t: int) -> float:
        """P(pass) at joint ``state`` ``(2, 4)`` and control step ``t``."""
        intent = intent_points(self.scenario, state, t)
        p = self.person
        m = self.belief(memory, state)
        return float(pass_probability(m, intent["yield"], intent["pass"], p.beta, p.loss))

    def choose(
        self, state: np.ndarray, memory: Memory, rng: np.random.Generator, t: int
    ) -> tuple[str, Memory]:
        """Pass with ``pass_probability`` (one uniform draw), and remember the choice."""
        choice = "pass" if rng.random() < self.pass_probability(memory, state, t) else "yield"
        at = np.asarray(state, dtype=float).round(6).tolist()
        return choice, {**memory, "chose": choice, "at": at}

    # -- driving -----------------------------------------------------------------------
    def act(
        self, now: Moment, memory: Memory, rng: np.random.Generator
    ) -> tuple[np.ndarray, Memory]:
        """Its nominal route until the clip's end, then the manoeuvre of its choice."""
        sc, state = self.scenario, np.asarray(now.state, dtype=float)
        if memory.get("cruise") is None:
            nominal = sc.nominal.get("human")
            cruise = nominal.speed if nominal is not None and nominal.speed is not None else None
            if cruise is None:
                cruise = float(np.hypot(*dynamics.velocity(state[HUMAN], sc.human)))
            memory = {**memory, "cruise": cruise}
        if now.t < self.decide_at:
            nominal = sc.nominal.get("human")
            route = sc.route("human", nominal.route if nominal else None)
            u = controllers.follow_route(state[None, HUMAN], route, memory["cruise"], sc.human)
            return u[0], memory
        if memory.get("chose") is None:
            _, memory = self.choose(state, memory, rng, now.t)
        driver = ScriptedHuman(sc, memory["chose"], np.asarray(memory["at"], dtype=float))
        return driver.control(state, (now.t - self.decide_at) * sc.dt), memory

    # -- learning ----------------------------------------------------------------------
    def end_interaction(
        self, memory: Memory, states: np.ndarray, points: float | None = None
    ) -> Memory:
        """Count a pass's outcome (recency-weighted); keep the points it was paid."""
        mem = super().end_interaction(memory, states, points)
        if points is None:
            points = points_of(
                measure(self.scenario, np.asarray(states)[None]).records()[0], self.scenario.dt
            )
        if memory.get("chose") == "pass":
            a, b = outcome_counts(
                memory["gave_way"],
                memory["held_on"],
                True,
                gave_way(self.scenario, states),
                self.person.recency,
            )
            mem["gave_way"], mem["held_on"] = round(float(a), 9), round(float(b), 9)
        mem.update(
            chose=None, at=None, cruise=None, earned=[*memory["earned"], round(float(points), 1)]
        )
        return mem


class ThresholdLearner(OutcomeLearner):
    """Learns the robot's yield radius from where it gave way (see the module docstring)."""

    name = "threshold-learner"

    def __init__(
        self, scenario: Scenario, config: PlannerConfig | None = None, person: Person | None = None
    ) -> None:
        if not has_radius(scenario):
            raise ValueError(
                f"the threshold learner needs a robot whose yield radius decides a pass (the "
                f"drone crossing); in {scenario.name!r} it does not: use outcome-learner there"
            )
        super().__init__(scenario, config, person)
        self.grid = radius_grid(scenario)
        self.r_prior = nominal_radius(scenario)

    def initial_memory(self) -> Memory:
        return {**super().initial_memory(), "radii": []}

    def log_posterior(self, memory: Memory) -> np.ndarray:
        """(1, G) the log posterior over the mean radius (unnormalised)."""
        p = self.person
        out = radius_prior(self.grid, self.r_prior, p.m0, p.kappa, p.spread)
        seen = memory["radii"]
        for age, (kind, distance) in enumerate(reversed(seen)):
            weight = p.recency**age
            out = out + weight * radius_loglik(self.grid, kind, distance, p.spread)
        return out

    def belief(self, memory: Memory, state: np.ndarray) -> float:
        r_need = needed_radius(self.scenario, np.asarray(state, dtype=float)[ROBOT])
        return float(
            radius_belief(self.log_posterior(memory), self.grid, r_need, self.person.spread)[0]
        )

    def end_interaction(
        self, memory: Memory, states: np.ndarray, points: float | None = None
    ) -> Memory:
        """Keep where the robot gave way (or held on to), whatever it chose."""
        mem = super().end_interaction(memory, states, points)
        kind, distance = radius_observation(self.scenario, states, self.decide_at)
        if np.isfinite(distance):
            mem["radii"] = [*memory["radii"], [kind, round(distance, 6)]]
        return mem
