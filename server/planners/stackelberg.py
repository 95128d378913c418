"""The Stackelberg robot (eq. 1), solved by batched enumeration and cross-entropy refinement.

Each control step the robot enumerates ``K_R`` manoeuvres of its own against
``K_H`` manoeuvres of the human (all ``K_R x K_H`` pairs scored in one
broadcast over the batched rollouts), lets the human model best-respond to
every robot candidate, takes the robot candidate whose anticipated outcome is
best for the robot, and refines it with a few cross-entropy iterations. The
previous plan, shifted by one control step, is always a candidate (warm start).

The planner is stateless: everything that carries over (previous plan,
interaction step, the random generator's state, and whatever the
modifications keep) lives in a JSON-ready ``memory`` dict that the caller
stores and hands back.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from server.planners.candidates import Candidates, ManeuverTables, generate_sets
from server.planners.config import PlannerConfig
from server.sim import dynamics
from server.sim.agents import ROBOT
from server.sim.fastmath import clip
from server.sim.rollout import PairRollout, score_pairs
from server.sim.scenarios.base import Scenario
from server.sim.world import on_road

Memory = dict[str, Any]


@dataclass(frozen=True)
class Prediction:
    """What the robot expects the human to do under its plan.

    human_actions : (H, 2) the human model's response; human_states, robot_states : (H + 1, 4).
    label : the human manoeuvre chosen, e.g. ``"own_lane@0"``.
    """

    human_actions: np.ndarray
    human_states: np.ndarray
    robot_states: np.ndarray
    label: str


class Plan(NamedTuple):
    """``plan()``'s answer: robot actions (H, 2) at ``plan_dt``, the prediction, the new memory;
    and the human's manoeuvres from this state when asked for (``plan_batch``)."""

    actions: np.ndarray
    prediction: Prediction
    memory: Memory
    options: list[Candidates] = []  # noqa: RUF012 (a NamedTuple default, never mutated)


@dataclass(frozen=True)
class Pairs:
    """Scores of ``K`` robot x ``M`` human trajectories in the planner's model.

    rollout : the pair rollout (collision with the safety margin).
    robot_off_road : (K, H) bool.
    """

    rollout: PairRollout
    robot_off_road: np.ndarray

    def robots(self, k: int) -> Pairs:
        """The first ``k`` robot trajectories' pairs (the manoeuvres, without the warm start)."""
        return Pairs(self.rollout.robots(k), self.robot_off_road[..., :k, :])


def rng_state(rng: np.random.Generator) -> dict[str, Any]:
    """A generator's state as plain data (what a planner keeps in memory)."""
    return rng.bit_generator.state


def restore_rng(memory: Memory, seed: int | None = None) -> np.random.Generator:
    """The generator saved in ``memory`` by the last ``plan()``, else a fresh one from ``seed``."""
    rng = np.random.default_rng(seed)
    if memory.get("rng") is not None:
        rng.bit_generator.state = memory["rng"]
    return rng


def shift_plan(prev: np.ndarray, fraction: float) -> np.ndarray:
    """Advance a plan ``(H, 2)`` by ``fraction`` planning steps (linear in time, 0..1 a step);
    the last action repeats."""
    whole = int(fraction)
    if whole:
        prev = np.concatenate([prev[whole:], np.repeat(prev[-1:], whole, axis=0)])
        fraction -= whole
    nxt = np.concatenate([prev[1:], prev[-1:]])
    return (1.0 - fraction) * prev + fraction * nxt


def _knot_weights(horizon: int, knots: int) -> np.ndarray:
    """(H, knots) hat functions: piecewise-linear interpolation through equally spaced knots."""
    if knots == 1:
        return np.ones((horizon, 1))
    where = np.linspace(0.0, knots - 1.0, horizon)
    return np.maximum(0.0, 1.0 - np.abs(where[:, None] - np.arange(knots)[None, :]))


class StackelbergPlanner:
    """Eq. (1): the robot leads, the human model best-responds to each robot candidate."""

    name = "stackelberg"

    def __init__(self, scenario: Scenario, config: PlannerConfig | None = None) -> None:
        self.scenario = scenario
        self.config = config or PlannerConfig()
        ratio = self.config.plan_dt / scenario.dt
        self.stride = round(ratio)
        if self.stride < 1 or abs(ratio - self.stride) > 1e-9:
            raise ValueError(
                f"plan_dt {self.config.plan_dt} must be a whole multiple of the scenario's "
                f"step {scenario.dt}"
            )
        # The planner's model of the world: the same scenario at the planning step.
        self.model = dataclasses.replace(scenario, dt=self.config.plan_dt)
        self.tables = ManeuverTables.of(scenario)
        self.costs = scenario.reward_set(self.config.rewards)
        # Separations are needed exactly only up to the largest radius any objective
        # tests them against (the margin; Belief Entropy's r/2 gaps); farther pairs
        # skip the separating-axis work.
        cfg = self.config
        self.reach = max(cfg.collision_margin, cfg.coop_radius / 2, cfg.aggressive_radius / 2)
        self.human_delay = min(
            round(self.config.human_reaction_time / self.config.plan_dt), self.config.horizon
        )
        self._knots = _knot_weights(self.config.horizon, self.config.ce_knots)
        self._lo, self._hi = _control_bounds(scenario.robot)

    @property
    def robot_costs(self) -> Any:
        """The robot's own reward set (what a human judging the robot reads it by)."""
        return self.costs

    # -- memory -----------------------------------------------------------------
    def initial_memory(self) -> Memory:
        return {"planner": self.name, "step": 0, "prev": None, "interactions": 0, "rng": None}

    def begin_interaction(self, memory: Memory | None) -> Memory:
        """The memory an interaction starts from: what was carried over (``None``: a first
        meeting), with the step count and the warm start of the last plan cleared."""
        start = dict(memory) if memory else self.initial_memory()
        start.update(step=0, prev=None)
        return start

    def end_interaction(self, memory: Memory, states: np.ndarray) -> Memory:
        """Carry memory over to the next interaction, given its observed (T + 1, 2, 4) states."""
        mem = dict(memory)
        mem.update(
            step=0, prev=None, advance=1, interactions=int(memory.get("interactions", 0)) + 1
        )
        return mem

    # -- hooks the modifications override ----------------------------------------
    # They see a batch of B worlds: pairs carry a leading B axis and memories are a list.
    def observe(self, state: np.ndarray, memory: Memory) -> None:
        """Note the current joint state ``(2, 4)`` in ``memory`` (in place) before planning."""

    def human_objective(self, pairs: Pairs, memories: list[Memory]) -> np.ndarray:
        """(B, K, M) what the human model maximises: its return against the committed plan."""
        return pairs.rollout.human_return

    def prepare(self, manoeuvres: Pairs, memories: list[Memory]) -> Any:
        """What ``robot_bonus`` needs from this step, computed once per plan (nothing here).

        ``manoeuvres`` are this step's enumerated candidates (what the robot could
        do), scored against the human set every evaluation uses.
        """
        return None

    def robot_bonus(self, pairs: Pairs, memories: list[Memory], context: Any) -> np.ndarray | float:
        """(B, K, M) terms a modification adds to the robot's objective (none here);
        ``context`` is what ``prepare`` made of this step."""
        return 0.0

    def perturb(
        self, actions: np.ndarray, prediction: Prediction, state: np.ndarray,
        memory: Memory, rng: np.random.Generator,
    ) -> np.ndarray:  # fmt: skip
        """The actions ``(H, 2)`` actually executed in one world (see ``perturb_batch``)."""
        batch = self.perturb_batch(
            np.asarray(actions, dtype=float)[None], [prediction],
            np.asarray(state, dtype=float)[None], [memory], [rng],
        )  # fmt: skip
        return batch[0]

    def perturb_batch(
        self, actions: np.ndarray, predictions: list[Prediction], states: np.ndarray,
        memories: list[Memory], rngs: list[np.random.Generator],
    ) -> np.ndarray:  # fmt: skip
        """The actions ``(B, H, 2)`` executed in ``B`` worlds: the plans themselves here."""
        return actions

    # -- the solve --------------------------------------------------------------
    def _enumerate(
        self, states: np.ndarray, mems: list[Memory], human_delays: tuple[int, ...] = ()
    ) -> _Enumerated:
        """This step's candidates in ``B`` worlds (``mems`` observe their states, in place)."""
        cfg = self.config
        b = len(states)
        for state, mem in zip(states, mems, strict=True):
            self.observe(state, mem)
        robot, humans = generate_sets(
            self.model, self.tables, states, cfg.horizon, (self.human_delay, *human_delays)
        )
        # The previous plan, shifted by what has passed since, is always a candidate.
        warm = np.zeros((b, 1, cfg.horizon, 2))
        has_warm = np.array([m.get("prev") is not None for m in mems])
        for i in np.flatnonzero(has_warm):
            prev = np.asarray(mems[i]["prev"], dtype=float)
            warm[i, 0] = shift_plan(prev, mems[i].get("advance", 1) / self.stride)
        warm_states = dynamics.rollout(
            states[:, None, ROBOT], warm, self.model.dt, self.model.robot
        )
        controls = np.concatenate([robot.controls, warm], axis=1)
        trajectories = np.concatenate([robot.states, warm_states], axis=1)
        pairs = self.score(trajectories, humans[0])
        k = robot.controls.shape[1]
        # What the robot could do: its manoeuvres, without the warm start.
        context = self.prepare(pairs.robots(k), mems)
        return _Enumerated(humans, controls, trajectories, pairs, context, has_warm, k)

    def bonus_at_response(self, states: np.ndarray, memories: list[Memory]) -> np.ndarray:
        """(B, K) what the modification adds to each enumerated robot manoeuvre's value, at
        the human model's response to it (0 for Stackelberg): the term that can make this
        robot choose otherwise. ``states`` ``(B, 2, 4)``; the memories are not changed."""
        mems = [dict(m) for m in memories]
        e = self._enumerate(np.asarray(states, dtype=float), mems)
        pairs = e.pairs.robots(e.manoeuvres)
        response = self.human_objective(pairs, mems).argmax(axis=-1)  # (B, K)
        bonus = np.broadcast_to(self.robot_bonus(pairs, mems, e.context),
                                pairs.rollout.robot_return.shape)  # fmt: skip
        return np.take_along_axis(bonus, response[..., None], axis=-1)[..., 0]

    def score(self, robot_states: np.ndarray, human: Candidates) -> Pairs:
        """Pairs of robot ``(B, K, H + 1, 4)`` and human ``(B, M, H + 1, 4)`` trajectories."""
        rollout = score_pairs(
            self.model, robot_states, human.states, self.config.collision_margin, self.costs,
            reach=self.reach,
        )  # fmt: skip
        return Pairs(rollout, ~on_road(self.model, robot_states[..., 1:, :]))

    def robot_progress(self, robot_states: np.ndarray) -> np.ndarray:
        """(..., K) metres each trajectory ``(..., K, H + 1, 4)`` covers along its heading."""
        # np.diff and a sum over (dx, dy), written out: the same operations, fewer calls.
        dx = robot_states[..., 1:, 0] - robot_states[..., :-1, 0]
        dy = robot_states[..., 1:, 1] - robot_states[..., :-1, 1]
        return np.sqrt(dx * dx + dy * dy).sum(-1)

    def leader_values(
        self, pairs: Pairs, memories: list[Memory], context: Any = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Robot value (B, K) of each candidate under the human model, and its response (B, K).

        ``context`` is ``prepare``'s for this step (made from ``pairs`` when None)."""
        cfg = self.config
        if context is None:
            context = self.prepare(pairs, memories)
        j_h = self.human_objective(pairs, memories)
        j_r = (
            pairs.rollout.robot_return
            - cfg.robot_off_road_penalty * pairs.robot_off_road.sum(-1)[..., None]
            + cfg.robot_progress_weight * self.robot_progress(pairs.rollout.robot_states)[..., None]
            + self.robot_bonus(pairs, memories, context)
        )
        response = j_h.argmax(axis=-1)
        if cfg.follower == "best":
            if response.ndim == 2:  # (B, K): a plan's; indexed, cheaper than take_along_axis
                b, k = response.shape
                return j_r[np.arange(b)[:, None], np.arange(k), response], response
            return np.take_along_axis(j_r, response[..., None], axis=-1)[..., 0], response
        logits = cfg.follower_beta * (j_h - j_h.max(axis=-1, keepdims=True))
        weights = np.exp(logits)
        weights /= weights.sum(axis=-1, keepdims=True)
        return (weights * j_r).sum(axis=-1), response

    def plan(
        self, state: np.ndarray, memory: Memory, rng: np.random.Generator, advance: int = 1
    ) -> Plan:
        """Plan from the joint state ``(2, 4)``; returns actions, prediction and new memory.

        ``advance`` is how many control steps pass before the next call (1:
        replan every step; ``stride``: every planning step, executing the
        first planned action throughout, as the plan itself assumes).
        """
        return self.plan_batch(np.asarray(state, dtype=float)[None], [memory], [rng], advance)[0]

    def plan_batch(
        self,
        states: np.ndarray,
        memories: list[Memory],
        rngs: list[np.random.Generator],
        advance: int = 1,
        human_delays: tuple[int, ...] = (),
    ) -> list[Plan]:
        """Plan for ``B`` worlds at once, each with its own memory and generator.

        ``states`` is ``(B, 2, 4)``. Every world's plan is exactly what ``plan``
        gives it alone (numpy works elementwise along the batch); batching only
        shares the per-call overhead, which is what a plan costs. With
        ``human_delays``, each plan also carries the human's manoeuvres from its
        state for those reaction delays (``Plan.options``), tracked in the same
        call, for a simulated human to choose among.
        """
        cfg = self.config
        states = np.asarray(states, dtype=float)
        b = len(states)
        worlds = np.arange(b)
        mems = [dict(m) for m in memories]
        e = self._enumerate(states, mems, human_delays)
        humans, human, controls, trajectories = e.humans, e.humans[0], e.controls, e.trajectories
        context, has_warm = e.context, e.has_warm
        values, response = self.leader_values(e.pairs, mems, context)
        values[~has_warm, -1] = -np.inf  # no previous plan: no warm start to choose
        k = values.argmax(axis=1)
        best_u, best_v = controls[worlds, k], values[worlds, k]
        best_m, best_x = response[worlds, k], trajectories[worlds, k]

        # Cross-entropy refinement of the robot's sequence against the same human set.
        std = np.asarray(cfg.ce_std, dtype=float)
        mean = best_u
        for _ in range(cfg.ce_iterations):
            knots = np.stack([g.normal(size=(cfg.ce_samples, cfg.ce_knots, 2)) for g in rngs])
            knots = knots * std
            # sum(axis=3) over the knots, written out in its order (a sum over an inner
            # axis adds one slice after another): fewer calls, the same numbers.
            terms = self._knots[None, None, :, :, None] * knots[:, :, None, :, :]
            noise = terms[:, :, :, 0]
            for j in range(1, cfg.ce_knots):
                noise = noise + terms[:, :, :, j]
            samples = clip(mean[:, None] + noise, self._lo, self._hi)
            xs = dynamics.rollout(states[:, None, ROBOT], samples, self.model.dt, self.model.robot)
            v, resp = self.leader_values(self.score(xs, human), mems, context)
            i = v.argmax(axis=1)
            better = v[worlds, i] > best_v
            best_u = np.where(better[:, None, None], samples[worlds, i], best_u)
            best_x = np.where(better[:, None, None], xs[worlds, i], best_x)
            best_m = np.where(better, resp[worlds, i], best_m)
            best_v = np.where(better, v[worlds, i], best_v)
            elites = np.argsort(-v, axis=1, kind="stable")[:, : max(cfg.ce_elites, 1)]
            mean = samples[worlds[:, None], elites].mean(axis=1)
            std = std * 0.5

        predictions = [
            Prediction(
                human_actions=human.controls[w, best_m[w]],
                human_states=human.states[w, best_m[w]],
                robot_states=best_x[w],
                label=human.labels[best_m[w]],
            )
            for w in range(b)
        ]
        executed = self.perturb_batch(best_u, predictions, states, mems, rngs)
        plans = []
        for w in range(b):
            mem = mems[w]
            mem["prev"] = best_u[w].tolist()
            mem["step"] = int(mem.get("step", 0)) + advance
            mem["advance"] = advance
            mem["rng"] = rng_state(rngs[w])
            options = [h.world(w) for h in humans[1:]]
            plans.append(Plan(executed[w], predictions[w], mem, options))
        return plans


class _Enumerated(NamedTuple):
    humans: list[Candidates]  # the human's manoeuvres per reaction delay, the model's first
    controls: np.ndarray  # (B, K + 1, H, 2) the robot's manoeuvres, then the warm start
    trajectories: np.ndarray  # (B, K + 1, H + 1, 4)
    pairs: Pairs  # every robot trajectory against the model's human manoeuvres
    context: Any  # ``prepare``'s, from the manoeuvres alone
    has_warm: np.ndarray  # (B,) bool: a previous plan to warm-start from
    manoeuvres: int  # K


def _control_bounds(spec: Any) -> tuple[np.ndarray, np.ndarray]:
    if spec.kind == "car":
        return np.array([-spec.max_steer, spec.min_accel]), np.array(
            [spec.max_steer, spec.max_accel]
        )
    return np.array([-spec.max_accel, -spec.max_accel]), np.array([spec.max_accel, spec.max_accel])
