"""Is each setting a real interaction? Numbers that say whether a stimulus is what it claims.

For seeded starts of a setting, the online trial is run exactly as a
participant meets it (``run_clip``, then ``run_outcome`` for each choice),
and the audit measures:

conflict_rate
    share of starts where both agents, each on its nominal route at its
    nominal speed (``Scenario.nominal``), would come within the planner's
    safety margin: both want the same space at about the same time.
robot_reacts
    share where the robot's path differs by more than 1 m between the two
    choices: the participant's choice matters to the robot.
clip_influence
    share where the clip shows the robot's influence attempt
    (``Scenario.influence``): ``"merge"``, it moves at least 1 m sideways
    towards the human's lane; ``"claim"``, at the end of the clip it would
    reach the conflict zone before the human at both agents' current
    speeds, and it did not slow down during the clip to get there.
pass_human_first, yield_robot_first
    share of passes in which the human went first, of yields in which the
    robot did.
collision_rate
    share of all outcomes (both choices) with contact.
points_pass_minus_yield
    mean and SD over starts of the points of passing minus those of yielding.
best_responder_yields
    share of starts where the Stackelberg simulated human, choosing at the
    end of the clip as the online bots do, would yield.
bonus_varies_share
    for a planner that adds a term to eq. (1) (Belief Entropy's lambda H(b'),
    State Entropy's): share of its planning states (clip and both outcomes) in
    which that term, at the human model's response to each of the robot's
    manoeuvres, differs across them by more than ``BONUS_VARIES`` (where it
    does not, the term cannot change what the robot does); by phase in
    ``bonus_varies_by_phase``. None for a planner without one.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from server import humans, planners
from server.planners.config import PlannerConfig
from server.sim import controllers, scenarios, world
from server.sim.agents import HUMAN, ROBOT
from server.sim.fastmath import norm2
from server.sim.scenarios.base import Scenario
from server.study import cores
from server.study.trial import CHOICES, TrialSpec, run_clip, run_outcome

# What a real interaction shows, per field, for the Stackelberg robot (issue 14's aims).
AIMS = {
    "conflict_rate": (">=", 0.9),
    "robot_reacts": (">=", 0.9),
    "clip_influence": (">=", 0.9),
    "pass_human_first": (">=", 0.9),
    "yield_robot_first": (">=", 0.9),
    "collision_rate": ("<=", 0.01),
    "best_responder_yields": (">=", 0.5),
}
BONUS_VARIES = 1e-6  # the term "differs across the manoeuvres" by more than this
REACT_M = 1.0  # the robot "reacts" when its paths under the two choices differ by more
MERGE_M = 1.0  # the highway clip shows the merge when the robot moves this far sideways
SPEED_TOLERANCE = 0.1  # m/s: "held its speed" allows for the controller's ripple


@dataclass(frozen=True)
class StartAudit:
    """What one seeded start measured (see the module's docstring for each quantity)."""

    conflict: bool
    robot_difference_m: float
    clip_influence: bool
    first: dict[str, str]
    collision: dict[str, bool]
    points: dict[str, float]
    min_distance_m: dict[str, float]
    best_responder_choice: str
    # Per phase (clip, yield, pass), each planning state's spread of the planner's added term.
    bonus_spread: dict[str, list[float]] | None = None


class _Watched:
    """A planner whose every planning call is noted (the states and memories it planned
    from), so the audit can ask what its added term was at each of them."""

    def __init__(self, planner: Any) -> None:
        self.planner = planner
        self.calls: list[tuple[np.ndarray, list[dict[str, Any]]]] = []

    def __getattr__(self, name: str) -> Any:
        return getattr(self.planner, name)

    def plan_batch(self, states: Any, memories: Any, *args: Any, **kwargs: Any) -> Any:
        self.calls.append((np.array(states), [dict(m) for m in memories]))
        return self.planner.plan_batch(states, memories, *args, **kwargs)

    def spreads(self) -> list[float]:
        """Each noted call's spread of the added term across the robot's manoeuvres."""
        out = []
        for states, memories in self.calls:
            bonus = self.planner.bonus_at_response(states, memories)
            out += (bonus.max(axis=1) - bonus.min(axis=1)).tolist()
        self.calls = []
        return out


def _adds_a_term(planner: Any) -> bool:
    return type(planner).robot_bonus is not planners.StackelbergPlanner.robot_bonus


def nominal_states(sc: Scenario, start: np.ndarray) -> np.ndarray:
    """Both agents on their nominal routes at their nominal speeds, ``(steps + 1, 2, 4)``."""
    plans = []
    for agent, spec in ((ROBOT, sc.robot), (HUMAN, sc.human)):
        nominal = sc.nominal[("robot", "human")[agent]]
        speed = nominal.speed if nominal.speed is not None else _speed(spec, start[agent])
        plans.append((sc.route(("robot", "human")[agent], nominal.route), speed, spec))
    states = [start]
    s = start
    for _ in range(sc.steps):
        u = np.stack(
            [
                controllers.follow_route(s[None, a], route, v, spec)[0]
                for a, (route, v, spec) in enumerate(plans)
            ]
        )
        s = world.step_worlds(sc, s, u)
        states.append(s)
    return np.asarray(states)


def conflict(sc: Scenario, start: np.ndarray, margin: float) -> bool:
    """Whether the nominal motions from ``start`` come within ``margin`` of each other."""
    nominal = nominal_states(sc, start)
    return bool(world.collide(sc, nominal[:, ROBOT], nominal[:, HUMAN], inflate=margin).any())


def _speed(spec: Any, state: np.ndarray) -> float:
    return float(state[3]) if spec.kind == "car" else float(np.hypot(state[2], state[3]))


def robot_difference(a: np.ndarray, b: np.ndarray) -> float:
    """Largest distance between the robot's positions in two interactions ``(T + 1, 2, 4)``."""
    return float(norm2(a[:, ROBOT, :2] - b[:, ROBOT, :2]).max())


def merge_shown(sc: Scenario, clip: np.ndarray) -> bool:
    """Whether the robot moved at least 1 m sideways towards the human's side in the clip."""
    axis = np.asarray(sc.progress_axis, dtype=float)
    across = np.array([-axis[1], axis[0]])
    towards = np.sign(float((clip[0, HUMAN, :2] - clip[0, ROBOT, :2]) @ across))
    moved = float((clip[-1, ROBOT, :2] - clip[0, ROBOT, :2]) @ across)
    return towards != 0 and towards * moved >= MERGE_M


def arrival_s(sc: Scenario, state: np.ndarray, agent: int) -> float:
    """Seconds until the agent's centre enters the conflict zone at its current speed."""
    name = ("robot", "human")[agent]
    spec = sc.agents[agent]
    if sc.conflict is not None and sc.conflict.contains(state[agent, :2]):
        return 0.0
    route = sc.route(name, sc.nominal[name].route)
    span = controllers.zone_span(route, sc.conflict) if sc.conflict is not None else None
    if span is None:
        return np.inf
    entry = span[0]
    along = float(controllers.project(state[None, agent, :2], route)[0])
    if along > entry:
        return np.inf  # past it
    return (entry - along) / max(_speed(spec, state[agent]), 0.1)


def claim_shown(sc: Scenario, clip: np.ndarray) -> bool:
    """Whether, at the clip's end, the robot would enter the conflict zone first at both
    agents' current speeds, having held or raised its own speed to get there."""
    robot = sc.robot
    lead = arrival_s(sc, clip[-1], HUMAN) - arrival_s(sc, clip[-1], ROBOT)
    kept_on = _speed(robot, clip[-1, ROBOT]) >= _speed(robot, clip[0, ROBOT]) - SPEED_TOLERANCE
    return lead > 0 and kept_on


def audit_start(setting: str, planner: str, params: dict[str, Any], seed: int) -> StartAudit:
    """Run one seeded trial with both choices and measure it."""
    sc = scenarios.get(setting)
    config = PlannerConfig.from_dict(params)
    spec = TrialSpec(setting, planner, params, seed, None)
    robot = spec.planner_for(sc)
    watched = _Watched(robot) if _adds_a_term(robot) else None
    clip = run_clip(spec, watched or robot)
    spreads = {"clip": watched.spreads()} if watched else None
    outcomes = {}
    for choice in CHOICES:
        outcomes[choice] = run_outcome(spec, clip, choice, watched or robot)
        if watched is not None and spreads is not None:
            spreads[choice] = watched.spreads()
    shown = (
        merge_shown(sc, clip.states) if sc.influence == "merge" else claim_shown(sc, clip.states)
    )
    # The best responder: the Stackelberg human with no decision noise.
    chooser = humans.make("stackelberg", sc, dataclasses.replace(config, human_beta=math.inf))
    choice, _ = chooser.choose(
        clip.states[-1], chooser.initial_memory(), np.random.default_rng(seed), sc.clip_steps
    )
    return StartAudit(
        conflict=conflict(sc, clip.start, config.collision_margin),
        robot_difference_m=robot_difference(outcomes["yield"].states, outcomes["pass"].states),
        clip_influence=shown,
        first={c: o.metrics["first"] for c, o in outcomes.items()},
        collision={c: bool(o.metrics["collision"]) for c, o in outcomes.items()},
        points={c: float(o.points) for c, o in outcomes.items()},
        min_distance_m={c: float(o.metrics["min_distance_m"]) for c, o in outcomes.items()},
        best_responder_choice=choice,
        bonus_spread=spreads,
    )


def summarise(
    setting: str, planner: str, rows: list[StartAudit], rewards: str | None = None
) -> dict[str, Any]:
    """The audit's fields over a setting's starts (planned with the reward set ``rewards``)."""
    rewards = rewards or scenarios.get(setting).default_rewards
    diff = np.array([r.points["pass"] - r.points["yield"] for r in rows])
    return {
        "setting": setting,
        "planner": planner,
        "rewards": rewards,
        "seeds": len(rows),
        "conflict_rate": _share(r.conflict for r in rows),
        "robot_reacts": _share(r.robot_difference_m > REACT_M for r in rows),
        "clip_influence": _share(r.clip_influence for r in rows),
        "pass_human_first": _share(r.first["pass"] == "human" for r in rows),
        "yield_robot_first": _share(r.first["yield"] == "robot" for r in rows),
        "collision_rate": _share(c for r in rows for c in r.collision.values()),
        "points_pass_minus_yield": {
            "mean": round(float(diff.mean()), 2),
            "sd": round(float(diff.std(ddof=1)), 2) if len(diff) > 1 else None,
        },
        "best_responder_yields": _share(r.best_responder_choice == "yield" for r in rows),
        "median_robot_difference_m": round(
            float(np.median([r.robot_difference_m for r in rows])), 2
        ),
        "median_min_distance_m": {
            c: round(float(np.median([r.min_distance_m[c] for r in rows])), 2) for c in CHOICES
        },
        **_bonus_shares(rows),
    }


def _bonus_shares(rows: list[StartAudit]) -> dict[str, Any]:
    """``bonus_varies_share`` over every planning state, and by phase (None without a term)."""
    if not rows or rows[0].bonus_spread is None:
        return {"bonus_varies_share": None, "bonus_varies_by_phase": None}
    phases = {k: [v for r in rows for v in (r.bonus_spread or {})[k]] for k in rows[0].bonus_spread}
    every = [v for values in phases.values() for v in values]
    return {
        "bonus_varies_share": _share(v > BONUS_VARIES for v in every),
        "bonus_varies_by_phase": {
            k: _share(v > BONUS_VARIES for v in vs) for k, vs in phases.items()
        },
    }


def _share(flags: Iterable[bool]) -> float:
    values = list(flags)
    return round(float(np.mean(values)), 3) if values else float("nan")


def _audit_job(job: tuple[str, str, dict[str, Any], int]) -> StartAudit:
    return audit_start(*job)


def audit(
    settings: list[str],
    planner_names: list[str],
    seeds: int,
    params: dict[str, Any] | None = None,
    processes: int | None = None,
    progress: Callable[[int], None] | None = None,
) -> list[dict[str, Any]]:
    """One summary per (setting, planner) over seeds ``0 .. seeds - 1``, in every core."""
    if seeds < 1:
        raise ValueError("--seeds must be at least 1")
    params = dict(params or {})
    config = PlannerConfig.from_dict(params)
    for s in settings:
        scenarios.get(s).reward_set(config.rewards)  # refuses an unknown setting or set
    jobs = [(s, p, params, seed) for s in settings for p in planner_names for seed in range(seeds)]
    results: list[StartAudit] = cores.each(_audit_job, jobs, processes, progress)
    out = []
    for i in range(0, len(jobs), seeds):
        setting, planner, _, _ = jobs[i]
        out.append(summarise(setting, planner, results[i : i + seeds], config.rewards))
    return out
