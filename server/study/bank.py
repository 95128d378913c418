"""A bank of trials, and whole studies of learners simulated from it in a second.

A learner (``server.humans.learners``) depends on a trial only through what it
sees at the clip's end (the intent points of each choice, and for the threshold
learner the radius a pass needs) and on the outcome of its choice (did the
robot give way; where it gave way or held on; its points, its lane progress;
the robot's reverse time). So against a robot whose behaviour does not change
with the interactions it has had (Stackelberg, Noise, the authors' switch: no
memory that alters a plan), a study of learners is, choice by choice, a draw of
trials from a bank of seeded starts, each simulated once with both choices
exactly as a participant meets it (``study.trial``: the clip, then each
outcome). ``simulate`` then runs many people (and many replicate studies) at
once with the learners' own rules, vectorised; ``influence calibrate`` fits a
population with it, thousands of studies at a time. A robot that learns from
its interactions (State Entropy's buffer, Belief Entropy's belief) cannot be
banked: it is simulated in the closed loop.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from server import planners
from server.humans import learners
from server.humans.manoeuvres import intent_points
from server.sim import scenarios
from server.sim.agents import ROBOT
from server.study import cores
from server.study.trial import CHOICES, TrialSpec, run_clip, run_outcomes

DATA = Path(__file__).parent / "data"  # the shipped bank (``analysis.calibration.BANK_FILE``)
BANKED = ("stackelberg", "noise", "belief-entropy-authors")  # robots whose plans keep no past
OUTCOME_FIELDS = (
    "points",
    "lane_progress_m",
    "robot_reversed_s",
    "worked",
    "radius_kind",
    "radius_m",
)


@dataclass(frozen=True)
class Bank:
    """``S`` seeded trials of one setting and robot, each with both choices' outcomes.

    intent_yield, intent_pass, r_need : (S,) what a learner sees at the clip's end.
    yield_*, pass_* : (S,) each outcome's ``OUTCOME_FIELDS``: the points shown, lane
        progress, the robot's reverse time, whether the robot gave way (``worked``: the
        human went first, no contact), and the threshold learner's radius observation.
    """

    setting: str
    planner: str
    params: dict[str, Any]
    seeds: np.ndarray
    intent_yield: np.ndarray
    intent_pass: np.ndarray
    r_need: np.ndarray
    outcomes: dict[str, dict[str, np.ndarray]]  # choice -> field -> (S,)

    def __len__(self) -> int:
        return len(self.seeds)

    def to_dict(self) -> dict[str, Any]:
        return {
            "setting": self.setting,
            "planner": self.planner,
            "params": self.params,
            "seeds": self.seeds.tolist(),
            "intent_yield": self.intent_yield.tolist(),
            "intent_pass": self.intent_pass.tolist(),
            "r_need": self.r_need.tolist(),
            "outcomes": {
                c: {k: v.tolist() for k, v in o.items()} for c, o in self.outcomes.items()
            },
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Bank:
        return cls(
            data["setting"],
            data["planner"],
            dict(data["params"]),
            np.asarray(data["seeds"], dtype=int),
            *(np.asarray(data[k], dtype=float) for k in ("intent_yield", "intent_pass", "r_need")),
            {
                c: {k: np.asarray(v, dtype=float) for k, v in o.items()}
                for c, o in data["outcomes"].items()
            },
        )


def bank_trial(setting: str, planner: str, params: dict[str, Any], seed: int) -> dict[str, Any]:
    """One seeded trial, both choices, as a bank keeps it (plain data)."""
    sc = scenarios.get(setting)
    spec = TrialSpec(setting, planner, params, seed, None)
    clip = run_clip(spec)
    end = clip.states[-1]
    intent = intent_points(sc, end, sc.clip_steps)
    threshold = learners.has_radius(sc)
    row: dict[str, Any] = {
        "seed": seed,
        "intent_yield": intent["yield"],
        "intent_pass": intent["pass"],
        "r_need": learners.needed_radius(sc, end[ROBOT]) if threshold else float("nan"),
    }
    for choice, o in run_outcomes(spec, clip).items():
        kind, radius = (
            learners.radius_observation(sc, o.states, sc.clip_steps)
            if threshold
            else (learners.HELD_ON, float("nan"))
        )
        row[choice] = {
            "points": o.points,
            "lane_progress_m": o.metrics["lane_progress_m"],
            "robot_reversed_s": o.metrics["robot_reversed_s"],
            "worked": float(o.metrics["first"] == "human" and not o.metrics["collision"]),
            "radius_kind": float(kind),
            "radius_m": radius,
        }
    return row


def _bank_job(job: tuple[str, str, dict[str, Any], int]) -> dict[str, Any]:
    return bank_trial(*job)


def build(
    setting: str,
    planner: str,
    seeds: Sequence[int],
    params: dict[str, Any] | None = None,
    processes: int | None = None,
    progress: Callable[[int], None] | None = None,
) -> Bank:
    """A bank of ``setting``'s trials with ``planner`` from ``seeds``, on every core."""
    if planner not in BANKED:
        raise ValueError(
            f"{planner!r} learns from its interactions, so its trials cannot be banked; "
            f"banked robots: {', '.join(BANKED)}"
        )
    planners.get(planner)
    params = dict(params or {})
    jobs = [(setting, planner, params, int(s)) for s in seeds]
    rows = cores.each(_bank_job, jobs, processes, progress, chunksize=2)
    return Bank(
        setting,
        planner,
        params,
        np.array([r["seed"] for r in rows], dtype=int),
        *(
            np.array([r[k] for r in rows], dtype=float)
            for k in ("intent_yield", "intent_pass", "r_need")
        ),
        {
            c: {k: np.array([r[c][k] for r in rows], dtype=float) for k in OUTCOME_FIELDS}
            for c in CHOICES
        },
    )


def save(banks: dict[str, Bank], path: str | Path) -> None:
    data = {name: b.to_dict() for name, b in banks.items()}
    Path(path).write_text(json.dumps(data) + "\n", encoding="utf-8")


def load(path: str | Path) -> dict[str, Bank]:
    data = json.loads(Path(path).read_text(encoding="utf-8"))
    return {name: Bank.from_dict(b) for name, b in data.items()}


# -- studies of learners ------------------------------------------------------------------
@dataclass(frozen=True)
class People:
    """``P`` people's parameters as arrays ``(P,)`` (one ``learners.Person`` per index)."""

    m0: np.ndarray
    kappa: np.ndarray
    beta: np.ndarray
    recency: np.ndarray
    loss: np.ndarray
    spread: np.ndarray

    @classmethod
    def of(cls, persons: Sequence[learners.Person]) -> People:
        return cls(
            *(np.array([getattr(p, f.name) for p in persons], dtype=float) for f in fields(cls))
        )

    def __len__(self) -> int:
        return len(self.m0)


@dataclass
class Minds:
    """What ``P`` learners carry from one interaction to the next (the vectorised memory)."""

    gave_way: np.ndarray  # (P,) outcome learner: passes in which the robot gave way
    held_on: np.ndarray  # (P,) ... and in which it did not
    radius: np.ndarray | None  # (P, G) threshold learner: recency-weighted log-likelihood

    @classmethod
    def fresh(cls, people: People, grid_size: int | None) -> Minds:
        n = len(people)
        radius = None if grid_size is None else np.zeros((n, grid_size))
        return cls(np.zeros(n), np.zeros(n), radius)


def simulate(
    blocks: Sequence[tuple[Bank, int]],
    people: People,
    rng: np.random.Generator,
    learner: str = "outcome-learner",
    minds: Minds | None = None,
    measures: Sequence[str] = ("points", "lane_progress_m", "robot_reversed_s"),
) -> tuple[dict[str, np.ndarray], Minds]:
    """``P`` learners meet each block's robot ``k`` times in turn (a setting's 12 trials;
    the drone study's two robots, 25 crossings each), keeping what they learn.

    Each interaction draws a trial of the block's bank for each person, with
    replacement. Returns the interactions' ``passed``, ``worked`` (the robot let a pass
    through) and ``measures`` (of ``OUTCOME_FIELDS``), each ``(P, sum k)``, and the minds.
    """
    if learner not in ("outcome-learner", "threshold-learner"):
        raise ValueError(f"no banked rule for {learner!r}")
    threshold = learner == "threshold-learner"
    n = len(people)
    sc = scenarios.get(blocks[0][0].setting)
    grid = learners.radius_grid(sc) if threshold else None
    if threshold:
        if not all(b.setting == sc.name for b, _ in blocks):
            raise ValueError("the threshold learner's blocks must share one setting")
        prior = learners.radius_prior(
            grid, learners.nominal_radius(sc), people.m0, people.kappa, people.spread
        )
    minds = minds or Minds.fresh(people, None if grid is None else len(grid))
    measures = tuple(measures)
    fields = {"worked", *measures, *(("radius_kind", "radius_m") if threshold else ())}
    out: dict[str, list[np.ndarray]] = {k: [] for k in ("passed", "worked", *measures)}
    for bank, k in blocks:
        for _ in range(k):
            idx = rng.integers(len(bank), size=n)
            if threshold:
                assert grid is not None and minds.radius is not None
                m = learners.radius_belief(
                    prior + minds.radius, grid, bank.r_need[idx], people.spread
                )
            else:
                m = learners.outcome_belief(people.m0, people.kappa, minds.gave_way, minds.held_on)
            p = learners.pass_probability(
                m, bank.intent_yield[idx], bank.intent_pass[idx], people.beta, people.loss
            )
            passed = rng.random(n) < p
            # Only the fields this study reads: each is a choice between two banked columns.
            got = {
                f: np.where(passed, bank.outcomes["pass"][f][idx], bank.outcomes["yield"][f][idx])
                for f in fields
            }
            minds.gave_way, minds.held_on = learners.outcome_counts(
                minds.gave_way, minds.held_on, passed, got["worked"], people.recency
            )
            if threshold:
                assert grid is not None and minds.radius is not None
                seen = np.isfinite(got["radius_m"])
                lik = learners.radius_loglik(
                    grid, got["radius_kind"], got["radius_m"], people.spread
                )
                decayed = people.recency[:, None] * minds.radius + lik
                minds.radius = np.where(seen[:, None], decayed, minds.radius)
            out["passed"].append(passed)
            for f in measures:
                out[f].append(got[f])
            out["worked"].append(passed & (got["worked"] > 0))
    return {f: np.stack(v, axis=1) for f, v in out.items()}, minds
