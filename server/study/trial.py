"""The online trial (DESIGN.md, 'Online trial'): clip, choice, closed-loop outcome, points.

Everything is a pure function of the trial's seed and the planner memory it
starts from, so the server can recompute any clip or outcome, ahead of time
or after a restart, and get the same numbers.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from server import planners
from server.humans.scripted import Nominal, ScriptedHuman, ScriptedHumans
from server.planners.config import PlannerConfig
from server.planners.policy import Replanning
from server.sim import dynamics, scenarios
from server.sim.agents import HUMAN, ROBOT
from server.sim.controllers import follow_route
from server.sim.episode import Episode, closed_loop
from server.sim.scenarios.base import Scenario

CHOICES = ("yield", "pass")


@dataclass(frozen=True)
class TrialSpec:
    setting: str
    planner: str
    params: dict[str, Any]
    seed: int
    memory: dict[str, Any] | None  # the planner memory before this interaction

    def planner_for(self, sc: Scenario) -> planners.StackelbergPlanner:
        return planners.make(self.planner, sc, PlannerConfig.from_dict(self.params))


@dataclass(frozen=True)
class Clip:
    start: np.ndarray  # (2, 4)
    states: np.ndarray  # (clip_steps + 1, 2, 4)
    controls: np.ndarray  # (clip_steps, 2, 2)
    memory: dict[str, Any]  # planner memory at the end of the clip (mid-interaction)
    robot_action: np.ndarray  # the action the robot is holding when the clip ends


@dataclass(frozen=True, kw_only=True)
class Outcome(Episode):
    """The whole interaction (clip and rest) after the participant's ``choice``."""

    choice: str


def frames(sc: Scenario, states: np.ndarray) -> list[list[list[float]]]:
    """Per step, each agent's ``[x, y, heading]`` for the browser to draw."""
    out = []
    for s in states:
        row = []
        for agent, spec in ((ROBOT, sc.robot), (HUMAN, sc.human)):
            row.append([round(float(s[agent, 0]), 4), round(float(s[agent, 1]), 4),
                        round(float(dynamics.heading(s[agent], spec)), 4)])  # fmt: skip
        out.append(row)
    return out


def still(sc: Scenario) -> list[list[float]]:
    """One typical start of the scenario (seed 0), as a frame, for the instructions' pictures."""
    return frames(sc, sc.sample_initial(np.random.default_rng(0))[None])[0]


def digest(data: Any) -> str:
    return hashlib.sha256(json.dumps(data, separators=(",", ":")).encode()).hexdigest()


def trial_hashes(sc: Scenario, shown: list[Any]) -> tuple[str, str]:
    """(clip hash, outcome hash) of a whole interaction's frames: what a trial row stores."""
    return digest(shown[: sc.clip_steps + 1]), digest(shown)


def _alike(specs: Sequence[TrialSpec]) -> None:
    """Refuse a batch whose trials do not share one planner (setting, planner, parameters)."""
    if not specs:
        raise ValueError("a batch needs at least one trial")
    first = specs[0]
    for s in specs[1:]:
        if (s.setting, s.planner, s.params) != (first.setting, first.planner, first.params):
            raise ValueError("trials planned in lockstep must share setting, planner and params")


def run_clips(
    specs: Sequence[TrialSpec], planner: planners.StackelbergPlanner | None = None
) -> list[Clip]:
    """The clips of ``B`` trials alike in setting, planner and parameters, in lockstep: one
    planning call a step serves every trial (``plan_batch`` plans each world as it would
    alone, so each clip is the one ``run_clip`` gives it alone)."""
    _alike(specs)
    sc = scenarios.get(specs[0].setting)
    planner = planner or specs[0].planner_for(sc)
    starts = np.stack([sc.sample_initial(np.random.default_rng(s.seed)) for s in specs])
    memories = [planner.begin_interaction(s.memory) for s in specs]
    rngs = [planners.restore_rng(m, s.seed) for m, s in zip(memories, specs, strict=True)]
    robot = Replanning(planner, memories, rngs)
    states, controls = closed_loop(sc, starts, robot, _Nominals(sc, starts), 0, sc.clip_steps)
    assert robot.held is not None  # the clip is at least one step long
    return [
        Clip(starts[b], states[b], controls[b], robot.memories[b], robot.held[b])
        for b in range(len(specs))
    ]


def run_clip(spec: TrialSpec, planner: planners.StackelbergPlanner | None = None) -> Clip:
    """The start of the interaction: the robot plans, the human car keeps to its nominal
    route and speed (what it would do on its own). ``planner``: the spec's, already made."""
    return run_clips([spec], planner)[0]


class _Nominals:
    """``B`` humans on their own (``Nominal``), one route, each at its own cruise speed."""

    def __init__(self, sc: Scenario, starts: np.ndarray) -> None:
        rows = [Nominal(sc, s) for s in starts]
        self.sc, self.route = sc, rows[0].route
        self.cruise = np.array([r.cruise for r in rows], dtype=float)

    def act(self, states: np.ndarray, t: int, plans: Any) -> np.ndarray:
        return follow_route(states[:, HUMAN], self.route, self.cruise, self.sc.human)


def run_outcomes_of(
    specs: Sequence[TrialSpec],
    clips: Sequence[Clip],
    choices: tuple[str, ...] = CHOICES,
    planner: planners.StackelbergPlanner | None = None,
) -> list[dict[str, Outcome]]:
    """The outcome of each of ``choices`` for each of ``B`` trials alike (``run_clips``), all
    ``B x len(choices)`` worlds in lockstep: each outcome is the one planned alone."""
    if not set(choices) <= set(CHOICES):
        raise ValueError(f"choice must be one of {CHOICES}")
    if len(specs) != len(clips):
        raise ValueError("one clip per trial")
    _alike(specs)
    sc = scenarios.get(specs[0].setting)
    planner = planner or specs[0].planner_for(sc)
    worlds = [(spec, clip, c) for spec, clip in zip(specs, clips, strict=True) for c in choices]
    memories = [dict(clip.memory) for _, clip, _ in worlds]
    rngs = [planners.restore_rng(m, w[0].seed) for m, w in zip(memories, worlds, strict=True)]
    held = np.stack([np.asarray(clip.robot_action, dtype=float) for _, clip, _ in worlds])
    robot = Replanning(planner, memories, rngs, held=held)
    human = ScriptedHumans(
        [ScriptedHuman(sc, c, clip.states[-1], chosen_at=sc.clip_steps) for _, clip, c in worlds]
    )
    starts = np.stack([clip.states[-1] for _, clip, _ in worlds])
    rest, rest_u = closed_loop(sc, starts, robot, human, sc.clip_steps, sc.steps - sc.clip_steps)
    out: list[dict[str, Outcome]] = [{} for _ in specs]
    for b, (spec, clip, choice) in enumerate(worlds):
        traj = np.concatenate([clip.states, rest[b, 1:]])
        episode = Episode.measured(
            sc, traj, np.concatenate([clip.controls, rest_u[b]]),
            robot_memory_before=spec.memory,
            robot_memory_after=planner.end_interaction(robot.memories[b], traj),
        )  # fmt: skip
        out[b // len(choices)][choice] = Outcome(choice=choice, **vars(episode))
    return out


def run_outcomes(
    spec: TrialSpec,
    clip: Clip,
    choices: tuple[str, ...] = CHOICES,
    planner: planners.StackelbergPlanner | None = None,
) -> dict[str, Outcome]:
    """The outcome of each of ``choices``, planned together: one planning call a step
    serves every choice (``plan_batch`` plans each world as it would alone), so each
    outcome is the one ``run_outcome`` gives, for the cost of little more than one."""
    return run_outcomes_of([spec], [clip], choices, planner)[0]


def run_outcome(
    spec: TrialSpec, clip: Clip, choice: str, planner: planners.StackelbergPlanner | None = None
) -> Outcome:
    """The rest of the interaction, closed loop, with the human carrying out ``choice``."""
    if choice not in CHOICES:
        raise ValueError(f"choice must be one of {CHOICES}")
    return run_outcomes(spec, clip, (choice,), planner)[choice]


def run_trials(specs: Sequence[TrialSpec]) -> list[tuple[Clip, dict[str, Outcome]]]:
    """Clip and both outcomes of any trials, those alike (one planner) in lockstep, in the
    order given: what the server's simulation workers run for every trial waiting."""
    groups: dict[str, list[int]] = {}
    for i, s in enumerate(specs):
        groups.setdefault(digest([s.setting, s.planner, s.params]), []).append(i)
    out: list[Any] = [None] * len(specs)
    for members in groups.values():
        batch = [specs[i] for i in members]
        planner = batch[0].planner_for(scenarios.get(batch[0].setting))
        clips = run_clips(batch, planner)
        for i, clip, outcomes in zip(
            members, clips, run_outcomes_of(batch, clips, CHOICES, planner), strict=True
        ):
            out[i] = (clip, outcomes)
    return out
