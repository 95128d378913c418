"""Planner parameters: documented defaults, settable per study condition."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Any, Literal


@dataclass(frozen=True)
class PlannerConfig:
    """Every tunable of the four robot planners.

    Solving eq. (1)
        rewards : what the robot and its model of the human maximise: ``"paper"``
            (eqs. U1-U2, exactly), the name of one of the scenario's shaped
            reward sets (``"authors"``: the costs of the authors' study code,
            see ``server.sim.shaped``), or None (default): the scenario's own
            ``default_rewards``, the set in which its interaction is real
            (``influence audit``). Scores always use the paper's rewards.
        horizon : plan length in planning steps (default 10).
        plan_dt : planning step in seconds, a whole multiple of the scenario's
            step (default 0.3 s: a 3 s look-ahead; the robot still replans at
            every control step and executes the first action).
        follower : ``"best"`` (the human model best-responds, eq. 1) or
            ``"softmax"`` (noisy-rational, weights ``exp(follower_beta * R_H)``).
        collision_margin : metres each body is grown by when the planner
            checks contact, covering what happens between planning steps.
        robot_off_road_penalty : planner-internal cost per planning step the
            robot's centre is off the road (not part of any score).
        robot_progress_weight : a tie-breaker, per metre the robot travels
            (default 0.001). When no candidate changes what the human does
            (nobody near), eq. (1) is indifferent; this keeps the robot
            driving on instead of taking the first candidate, a stop.
        human_reaction_time : seconds the human model keeps its current speed
            before it can respond (default 0.6 s, two planning steps). Without
            it the model's human can always brake at the last instant, so a
            robot that assumes it will gives way only once contact can no
            longer be avoided.
        ce_iterations, ce_samples, ce_elites, ce_knots, ce_std : cross-entropy
            refinement around the best enumerated plan; perturbations are
            piecewise-linear through ``ce_knots`` knots with per-control
            standard deviations ``ce_std`` (steering rad, acceleration m/s^2;
            for the drone both are m/s^2), halved each iteration.

    Noise (eq. 2)
        noise_std : per-control standard deviations, Sigma = diag(noise_std**2).
        noise_delta : threshold delta on the predicted per-step robot reward;
            the default -10 means "no predicted collision".
        noise_probability : required probability that every predicted step
            stays at or above delta.
        noise_samples : draws used to estimate that probability at each scale.
        noise_shrink, noise_max_shrinks : Sigma is scaled by ``noise_shrink**2``
            up to this many times; after that the plan is used without noise.

    State Entropy (eq. 3)
        state_lambda : weight of log(distance to the nearest past trajectory).
        buffer_size : past interactions kept (oldest dropped first).
        state_eps : added inside the log so an identical trajectory is finite.

    Belief Entropy (eqs. 4-5)
        belief_lambda : weight of the entropy of the human's next belief.
        belief_update : ``"normalised"`` (default): eq. (4) as its cited sources
            define it, a choice probability normalised per hypothesis over the
            robot's alternatives (``server.planners.belief``); ``"literal"``:
            ``b <- b * exp(beta * R_R^theta(xi))`` without the normaliser.
        belief_beta : the human's rationality coefficient for the robot in eq. (4).
        belief_coordination : the cooperative hypothesis' coordination term.
            ``"robot"`` (default): the robot's own, as it plans (under a shaped
            reward set its near term; under the paper's rewards eq. U1's contact
            term at the planner's margin, ``coop_radius``). ``"radius"``: -10 a
            step within ``coop_radius`` under every reward set (the earlier reading).
        coop_radius, aggressive_radius : the hypotheses' contact terms:
            -10 a step whenever the gap between the bodies is below the radius.
            Cooperative: 1 m, the planner's own 0.5 m margin on each body (eq.
            U1's collision term as the robot plans with it); aggressive: 0,
            actual contact only.
        belief_prior : initial (cooperative, aggressive) belief.

    The authors' drone (``belief-entropy-authors``)
        authors_press_probability : the chance, drawn at each interaction, that
            the robot presses on (no margin, contact only) instead of planning as
            the Stackelberg robot: .75, as in the authors' study code.

    Simulated humans
        human_beta : Boltzmann rationality of a simulated human choosing among its
            manoeuvres, per point (reward-second) of its predicted return over the
            look-ahead (infinity: always the best). The default 0.1 makes a
            manoeuvre 10 points worse (1.25 s of driving at 8 m/s) e times less
            likely, and one that it expects to cost a planning step of contact
            (30 points) about one in twenty against the best: people sometimes
            test a threat. The draw is made once per interaction (Gumbel noise
            per manoeuvre), so a human who tests the robot keeps testing it.
    """

    rewards: str | None = None
    horizon: int = 10
    plan_dt: float = 0.3
    follower: Literal["best", "softmax"] = "best"
    follower_beta: float = 1.0
    collision_margin: float = 0.5
    robot_off_road_penalty: float = 10.0
    human_reaction_time: float = 0.6
    robot_progress_weight: float = 1e-3
    ce_iterations: int = 2
    ce_samples: int = 24
    ce_elites: int = 6
    ce_knots: int = 3
    ce_std: tuple[float, float] = (0.15, 1.0)

    noise_std: tuple[float, float] = (0.05, 1.0)
    noise_delta: float = -10.0
    noise_probability: float = 0.9
    noise_samples: int = 64
    noise_shrink: float = 0.5
    noise_max_shrinks: int = 4

    state_lambda: float = 2.0
    buffer_size: int = 10
    state_eps: float = 1e-3

    belief_lambda: float = 100.0
    belief_update: Literal["normalised", "literal"] = "normalised"
    belief_beta: float = 1.0
    belief_coordination: Literal["robot", "radius"] = "robot"
    coop_radius: float = 1.0
    aggressive_radius: float = 0.0
    belief_prior: tuple[float, float] = (0.5, 0.5)

    authors_press_probability: float = 0.75

    human_beta: float = 0.1

    def __post_init__(self) -> None:
        problems = []
        for name in ("horizon", "ce_samples", "ce_knots", "noise_samples", "buffer_size"):
            if getattr(self, name) < 1:
                problems.append(f"{name} must be at least 1")
        for name in ("ce_iterations", "noise_max_shrinks", "ce_elites"):
            if getattr(self, name) < 0:
                problems.append(f"{name} must be >= 0")
        if self.ce_elites > self.ce_samples:
            problems.append("ce_elites must not exceed ce_samples")
        if self.belief_coordination not in ("robot", "radius"):
            problems.append("belief_coordination must be 'robot' or 'radius'")
        if self.belief_update not in ("normalised", "literal"):
            problems.append("belief_update must be 'normalised' or 'literal'")
        if not self.human_beta > 0:
            problems.append("human_beta must be positive (inf: always the best)")
        for name in ("plan_dt", "follower_beta", "belief_beta", "state_eps"):
            if getattr(self, name) <= 0:
                problems.append(f"{name} must be positive")
        for name in (
            "collision_margin", "state_lambda", "belief_lambda", "robot_off_road_penalty",
            "human_reaction_time", "robot_progress_weight",
        ):  # fmt: skip
            if getattr(self, name) < 0:
                problems.append(f"{name} must be >= 0")
        if self.follower not in ("best", "softmax"):
            problems.append("follower must be 'best' or 'softmax'")
        if not 0.0 <= self.authors_press_probability <= 1.0:
            problems.append("authors_press_probability must be in [0, 1]")
        if not 0.0 <= self.noise_probability <= 1.0:
            problems.append("noise_probability must be in [0, 1]")
        if not 0.0 < self.noise_shrink < 1.0:
            problems.append("noise_shrink must be in (0, 1)")
        if min(self.noise_std) < 0 or min(self.ce_std) < 0:
            problems.append("standard deviations must be >= 0")
        if not 0 <= self.aggressive_radius <= self.coop_radius:
            problems.append("need 0 <= aggressive_radius <= coop_radius")
        if min(self.belief_prior) <= 0:
            problems.append("belief_prior entries must be positive")
        if problems:
            raise ValueError("; ".join(problems))

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> PlannerConfig:
        """Build from a study condition's parameters; unknown names are refused."""
        known = {f.name: f for f in fields(cls)}
        unknown = sorted(set(data) - set(known))
        if unknown:
            raise ValueError(f"unknown planner parameters: {', '.join(unknown)}")
        values = {
            k: tuple(float(x) for x in v) if isinstance(v, list | tuple) else v
            for k, v in data.items()
        }
        if values.get("human_beta") in ("inf", "infinity"):
            values["human_beta"] = math.inf  # JSON has no infinity
        if not isinstance(values.get("rewards", ""), str | None):
            raise ValueError("rewards must be the name of a reward set, e.g. 'paper' or 'authors'")
        return cls(**values)
