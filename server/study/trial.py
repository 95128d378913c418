"""The online trial (DESIGN.md, 'Online trial'): clip, choice, closed-loop outcome, points.

Everything is a pure function of the trial's seed and the planner memory it
starts from, so the server can recompute any clip or outcome, ahead of time
or after a restart, and get the same numbers.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from typing import Any

import numpy as np

from server import planners
from server.humans.scripted import Nominal, ScriptedHuman
from server.planners.config import PlannerConfig
from server.planners.policy import Replanning
from server.sim import dynamics, scenarios
from server.sim.agents import HUMAN, ROBOT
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


def run_clip(spec: TrialSpec, planner: planners.StackelbergPlanner | None = None) -> Clip:
    """The start of the interaction: the robot plans, the human car keeps to its nominal
    route and speed (what it would do on its own). ``planner``: the spec's, already made."""
    sc = scenarios.get(spec.setting)
    start = sc.sample_initial(np.random.default_rng(spec.seed))
    planner = planner or spec.planner_for(sc)
    memory = planner.begin_interaction(spec.memory)
    robot = Replanning(planner, [memory], [planners.restore_rng(memory, spec.seed)])
    states, controls = closed_loop(sc, start[None], robot, Nominal(sc, start), 0, sc.clip_steps)
    assert robot.held is not None  # the clip is at least one step long
    return Clip(start, states[0], controls[0], robot.memories[0], robot.held[0])


class _EachRow:
    """``B`` one-world human policies acting as one batch, row ``b`` by ``humans[b]``."""

    def __init__(self, humans: list[ScriptedHuman]) -> None:
        self.humans = humans

    def act(self, states: np.ndarray, t: int, plans: Any) -> np.ndarray:
        rows = [
            h.act(states[b : b + 1], t, None if plans is None else plans[b : b + 1])
            for b, h in enumerate(self.humans)
        ]
        return np.concatenate(rows)


def run_outcomes(
    spec: TrialSpec,
    clip: Clip,
    choices: tuple[str, ...] = CHOICES,
    planner: planners.StackelbergPlanner | None = None,
) -> dict[str, Outcome]:
    """The outcome of each of ``choices``, planned together: one planning call a step
    serves every choice (``plan_batch`` plans each world as it would alone), so each
    outcome is the one ``run_outcome`` gives, for the cost of little more than one."""
    if not set(choices) <= set(CHOICES):
        raise ValueError(f"choice must be one of {CHOICES}")
    sc = scenarios.get(spec.setting)
    planner = planner or spec.planner_for(sc)
    memories = [dict(clip.memory) for _ in choices]
    rngs = [planners.restore_rng(m, spec.seed) for m in memories]
    held = np.repeat(np.asarray(clip.robot_action, dtype=float)[None], len(choices), axis=0)
    robot = Replanning(planner, memories, rngs, held=held)
    human = _EachRow(
        [ScriptedHuman(sc, c, clip.states[-1], chosen_at=sc.clip_steps) for c in choices]
    )
    starts = np.repeat(clip.states[-1][None], len(choices), axis=0)
    rest, rest_u = closed_loop(sc, starts, robot, human, sc.clip_steps, sc.steps - sc.clip_steps)
    out = {}
    for b, choice in enumerate(choices):
        traj = np.concatenate([clip.states, rest[b, 1:]])
        episode = Episode.measured(
            sc, traj, np.concatenate([clip.controls, rest_u[b]]),
            robot_memory_before=spec.memory,
            robot_memory_after=planner.end_interaction(robot.memories[b], traj),
        )  # fmt: skip
        out[choice] = Outcome(choice=choice, **vars(episode))
    return out


def run_outcome(
    spec: TrialSpec, clip: Clip, choice: str, planner: planners.StackelbergPlanner | None = None
) -> Outcome:
    """The rest of the interaction, closed loop, with the human carrying out ``choice``."""
    if choice not in CHOICES:
        raise ValueError(f"choice must be one of {CHOICES}")
    sc = scenarios.get(spec.setting)
    planner = planner or spec.planner_for(sc)
    memory = dict(clip.memory)
    rng = planners.restore_rng(memory, spec.seed)
    robot = Replanning(planner, [memory], [rng], held=np.asarray(clip.robot_action)[None])
    human = ScriptedHuman(sc, choice, clip.states[-1], chosen_at=sc.clip_steps)
    rest, rest_u = closed_loop(
        sc, clip.states[-1][None], robot, human, sc.clip_steps, sc.steps - sc.clip_steps
    )
    traj = np.concatenate([clip.states, rest[0, 1:]])
    episode = Episode.measured(
        sc, traj, np.concatenate([clip.controls, rest_u[0]]),
        robot_memory_before=spec.memory,
        robot_memory_after=planner.end_interaction(robot.memories[0], traj),
    )  # fmt: skip
    return Outcome(choice=choice, **vars(episode))
