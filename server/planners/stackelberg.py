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

from server.planners.candidates import Candidates, ManeuverTables, generate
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
    """``plan()``'s answer: robot actions (H, 2) at ``plan_dt``, the prediction, the new memory."""

    actions: np.ndarray
    prediction: Prediction
    memory: Memory


@dataclass(frozen=True)
class Pairs:
    """Scores of ``K`` robot x ``M`` human trajectories in the planner's model.

    rollout : the pair rollout (collision with the safety margin).
    robot_off_road : (K, H) bool.
    """

    rollout: PairRollout
    robot_off_road: np.ndarray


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
        self.human_delay = min(
            round(self.config.human_reaction_time / self.config.plan_dt), self.config.horizon
        )
        self._knots = _knot_weights(self.config.horizon, self.config.ce_knots)
        self._lo, self._hi = _control_bounds(scenario.robot)

    # -- memory -----------------------------------------------------------------
    def initial_memory(self) -> Memory:
        return {"planner": self.name, "step": 0, "prev": None, "interactions": 0, "rng": None}

    def end_interaction(self, memory: Memory, states: np.ndarray) -> Memory:
        """Carry memory over to the next interaction, given its observed (T + 1, 2, 4) states."""
        mem = dict(memory)
        mem.update(
            step=0, prev=None, advance=1, interactions=int(memory.get("interactions", 0)) + 1
        )
        return mem

    # -- hooks the modifications override ----------------------------------------
    def observe(self, state: np.ndarray, memory: Memory) -> None:
        """Note the current joint state ``(2, 4)`` in ``memory`` (in place) before planning."""

    def human_objective(self, pairs: Pairs, memory: Memory) -> np.ndarray:
        """(K, M) what the human model maximises: its return against the committed plan."""
        return pairs.rollout.human_return

    def robot_bonus(self, pairs: Pairs, memory: Memory, candidates: Pairs) -> np.ndarray | float:
        """(K, M) terms a modification adds to the robot's objective (none here).

        ``candidates`` are this step's enumerated manoeuvres (what the robot could do),
        scored against the same human set; ``pairs`` is what is being evaluated.
        """
        return 0.0

    def perturb(
        self, actions: np.ndarray, prediction: Prediction, state: np.ndarray,
        memory: Memory, rng: np.random.Generator,
    ) -> np.ndarray:  # fmt: skip
        """The actions actually executed (the plan itself here)."""
        return actions

    # -- the solve --------------------------------------------------------------
    def score(self, robot_states: np.ndarray, human: Candidates) -> Pairs:
        rollout = score_pairs(
            self.model, robot_states, human.states, self.config.collision_margin, self.costs
        )
        return Pairs(rollout, ~on_road(self.model, robot_states[:, 1:]))

    def robot_progress(self, robot_states: np.ndarray) -> np.ndarray:
        """(K,) metres each robot trajectory ``(K, H + 1, 4)`` covers along its own heading."""
        step = np.diff(robot_states[:, :, :2], axis=1)
        return np.sqrt((step * step).sum(-1)).sum(-1)

    def leader_values(
        self, pairs: Pairs, memory: Memory, candidates: Pairs | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Robot value (K,) of each candidate under the human model, and its response (K,).

        ``candidates`` (default: ``pairs`` themselves) are the enumerated manoeuvres."""
        cfg = self.config
        j_h = self.human_objective(pairs, memory)
        j_r = (
            pairs.rollout.robot_return
            - cfg.robot_off_road_penalty * pairs.robot_off_road.sum(-1)[:, None]
            + cfg.robot_progress_weight * self.robot_progress(pairs.rollout.robot_states)[:, None]
            + self.robot_bonus(pairs, memory, pairs if candidates is None else candidates)
        )
        response = j_h.argmax(axis=1)
        if cfg.follower == "best":
            return j_r[np.arange(len(j_r)), response], response
        logits = cfg.follower_beta * (j_h - j_h.max(axis=1, keepdims=True))
        weights = np.exp(logits)
        weights /= weights.sum(axis=1, keepdims=True)
        return (weights * j_r).sum(axis=1), response

    def plan(
        self, state: np.ndarray, memory: Memory, rng: np.random.Generator, advance: int = 1
    ) -> Plan:
        """Plan from the joint state ``(2, 4)``; returns actions, prediction and new memory.

        ``advance`` is how many control steps pass before the next call (1:
        replan every step; ``stride``: every planning step, executing the
        first planned action throughout, as the plan itself assumes).
        """
        cfg = self.config
        state = np.asarray(state, dtype=float)
        mem = dict(memory)
        self.observe(state, mem)
        robot, human = generate(self.model, self.tables, state, cfg.horizon, self.human_delay)
        controls, states = robot.controls, robot.states
        if mem.get("prev") is not None:
            warm = shift_plan(
                np.asarray(mem["prev"], dtype=float), mem.get("advance", 1) / self.stride
            )
            warm = warm[None]
            warm_states = dynamics.rollout(state[ROBOT], warm, self.model.dt, self.model.robot)
            controls = np.concatenate([controls, warm])
            states = np.concatenate([states, warm_states])

        enumerated = self.score(states, human)
        values, response = self.leader_values(enumerated, mem)
        k = int(values.argmax())
        best_u, best_v, best_m, best_x = controls[k], values[k], response[k], states[k]

        # Cross-entropy refinement of the robot's sequence against the same human set.
        std = np.asarray(cfg.ce_std, dtype=float)
        mean = best_u
        for _ in range(cfg.ce_iterations):
            knots = rng.normal(size=(cfg.ce_samples, cfg.ce_knots, 2)) * std
            noise = (self._knots[None, :, :, None] * knots[:, None, :, :]).sum(axis=2)
            samples = clip(mean[None] + noise, self._lo, self._hi)
            xs = dynamics.rollout(state[ROBOT], samples, self.model.dt, self.model.robot)
            v, resp = self.leader_values(self.score(xs, human), mem, enumerated)
            i = int(v.argmax())
            if v[i] > best_v:
                best_u, best_v, best_m, best_x = samples[i], v[i], resp[i], xs[i]
            elites = np.argsort(-v, kind="stable")[: max(cfg.ce_elites, 1)]
            mean = samples[elites].mean(axis=0)
            std = std * 0.5

        prediction = Prediction(
            human_actions=human.controls[best_m],
            human_states=human.states[best_m],
            robot_states=best_x,
            label=human.labels[best_m],
        )
        actions = self.perturb(best_u, prediction, state, mem, rng)
        mem["prev"] = best_u.tolist()
        mem["step"] = int(mem.get("step", 0)) + advance
        mem["advance"] = advance
        mem["rng"] = rng_state(rng)
        return Plan(actions, prediction, mem)


def _control_bounds(spec: Any) -> tuple[np.ndarray, np.ndarray]:
    if spec.kind == "car":
        return np.array([-spec.max_steer, spec.min_accel]), np.array(
            [spec.max_steer, spec.max_accel]
        )
    return np.array([-spec.max_accel, -spec.max_accel]), np.array([spec.max_accel, spec.max_accel])
