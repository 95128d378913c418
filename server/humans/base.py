"""What every simulated human is: a driver in the closed-loop simulator and a chooser online.

A simulated human keeps what it learns in a JSON-ready ``memory`` dict (as
the planners do), so a run can be stored and resumed. Each planning step
(``plan_dt``, the robot's grid) it forms a response over the planner's
horizon and holds its first action until the next planning step.

It is paid what a participant is paid: its manoeuvres are valued by the
human's reward of eq. (U2), the displayed points, whatever reward set the
robot plans with (``config.rewards``). That set is how the robot models a
human; a simulated human that judges the robot (the Belief human) reads it
as ``robot_costs``, the robot's own reward.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from server.humans.manoeuvres import points_against
from server.planners.candidates import Candidates, ManeuverTables, generate_sets
from server.planners.config import PlannerConfig
from server.planners.stackelberg import Prediction, StackelbergPlanner
from server.sim import dynamics
from server.sim.agents import ROBOT
from server.sim.rollout import PairRollout, score_pairs
from server.sim.scenarios.base import Scenario

Memory = dict[str, Any]


@dataclass(frozen=True)
class Response:
    """A human's plan over the horizon and the robot motion it expects.

    actions : (H, 2) at ``plan_dt``; human_states, robot_states : (H + 1, 4).
    """

    actions: np.ndarray
    human_states: np.ndarray
    robot_states: np.ndarray
    label: str


@dataclass(frozen=True)
class Moment:
    """What a simulated human sees at control step ``t``.

    state : (2, 4) the joint state. ``robot_plan``: the plan the robot made at this
    step, None where it made none. ``options``: the human's own manoeuvres from this
    state when the caller has them already (``StackelbergPlanner.plan_batch`` tracks
    them beside the robot's), None to generate them.
    """

    state: np.ndarray
    t: int
    robot_plan: Prediction | None = None
    options: Candidates | None = None


class SimulatedHuman:
    """Base class: subclasses say how the robot's motion is predicted (``respond``)."""

    name = "base"

    def __init__(self, scenario: Scenario, config: PlannerConfig | None = None) -> None:
        self.scenario = scenario
        self.config = config or PlannerConfig()
        self.stride = round(self.config.plan_dt / scenario.dt)
        self.horizon = self.config.horizon
        self.model = dataclasses.replace(scenario, dt=self.config.plan_dt)
        self.tables = ManeuverTables.of(scenario)
        # The human's own objective is U2 (None: the paper's rewards); the robot's reward
        # set is what it plans with, which a human that judges the robot needs.
        self.costs = None
        self.robot_costs = scenario.reward_set(self.config.rewards)

    # -- memory -------------------------------------------------------------------
    def initial_memory(self) -> Memory:
        return {"human": self.name, "interactions": 0, "held": None, "gumbel": None}

    def end_interaction(
        self, memory: Memory, states: np.ndarray, points: float | None = None
    ) -> Memory:
        """What the human carries to the next interaction, given its states ``(T + 1, 2, 4)``
        and the points it was shown for it (None: scored from the states, as the page does)."""
        return {
            **memory, "interactions": int(memory["interactions"]) + 1, "held": None,
            "gumbel": None,
        }  # fmt: skip

    # -- deciding -------------------------------------------------------------------
    def expected_robot(self, now: Moment, memory: Memory, rng: np.random.Generator) -> np.ndarray:
        """The robot's states ``(H + 1, 4)`` the human expects from ``now`` on (a
        Stackelberg human reads the robot's plan; others ignore it)."""
        raise NotImplementedError

    def value(self, pairs: PairRollout, memory: Memory) -> np.ndarray:
        """(M,) what the human makes of each of its manoeuvres against the expected robot."""
        return pairs.human_return[0]

    def respond(self, now: Moment, memory: Memory, rng: np.random.Generator) -> Response:
        """The human's response ``now``."""
        robot = self.expected_robot(now, memory, rng)
        human = now.options if now.options is not None else self.options(now.state)
        margin = self.config.collision_margin
        pairs = score_pairs(self.model, robot[None], human.states, margin, self.costs, reach=margin)
        m = self.pick(self.value(pairs, memory), memory)
        return Response(human.controls[m], human.states[m], robot, human.labels[m])

    def act(
        self, now: Moment, memory: Memory, rng: np.random.Generator
    ) -> tuple[np.ndarray, Memory]:
        """The control ``(2,)`` ``now``: replanned each planning step, then held."""
        if memory.get("gumbel") is None and math.isfinite(self.config.human_beta):
            # This interaction's taste for each manoeuvre (see ``pick``), drawn once.
            memory = {**memory, "gumbel": rng.gumbel(size=len(self.tables.human.labels)).tolist()}
        if now.t % self.stride == 0 or memory.get("held") is None:
            r = self.respond(now, memory, rng)
            memory = {**memory, "held": r.actions[0].tolist()}
        return np.asarray(memory["held"], dtype=float), memory

    def choice_values(
        self, state: np.ndarray, memory: Memory, rng: np.random.Generator, t: int
    ) -> dict[str, float]:
        """Points the human expects of each online choice from joint state ``(2, 4)`` at step
        ``t``: the choice's manoeuvre against the robot motion it expects, over the look-ahead."""
        robot = self.expected_robot(Moment(state, t), memory, rng)
        margin = self.config.collision_margin
        return points_against(self.scenario, self.model, state, robot, margin)

    def choose(
        self, state: np.ndarray, memory: Memory, rng: np.random.Generator, t: int
    ) -> tuple[str, Memory]:
        """The online study's choice at the end of a clip, and the memory that notes it.

        Boltzmann over what each choice leads to (``choice_values``):
        ``P(c) ~ exp(human_beta * points_c)``; an infinite ``human_beta`` takes the better.
        """
        values = self.choice_values(state, memory, rng, t)
        names = list(values)
        points_c = np.array([values[c] for c in names])
        if math.isfinite(self.config.human_beta):
            points_c = self.config.human_beta * points_c + rng.gumbel(size=len(names))
        return names[int(points_c.argmax())], memory

    # -- shared pieces ----------------------------------------------------------------
    def options(self, state: np.ndarray) -> Candidates:
        """The human's manoeuvres from ``state`` over the horizon (it acts at once)."""
        return generate_sets(self.model, self.tables, state, self.horizon, (0,))[1][0]

    def pick(self, values: np.ndarray, memory: Memory) -> int:
        """The manoeuvre chosen by values ``(M,)`` (returns summed over planning steps).

        Boltzmann: ``P(m) ~ exp(human_beta * points_m)``, points being the return in
        reward-seconds. It is drawn by the Gumbel-max trick with the interaction's
        noise from ``memory["gumbel"]``, so each decision is Boltzmann-distributed
        while the human keeps its lean (to test the robot, or not) through the
        interaction; an infinite ``human_beta`` (or no noise) takes the best.
        """
        beta, taste = self.config.human_beta, memory.get("gumbel")
        if not math.isfinite(beta) or taste is None:
            return int(values.argmax())
        return int((beta * self.config.plan_dt * values + np.asarray(taste)).argmax())

    def plan_seen(
        self, state: np.ndarray, robot_plan: Prediction | None, rng: np.random.Generator
    ) -> np.ndarray:
        """The robot's planned states ``(H + 1, 4)`` the human reads.

        Where no plan is handed over (the online study's choice), the plan a
        Stackelberg robot would make from this state.
        """
        if robot_plan is None:
            planner = StackelbergPlanner(self.scenario, self.config)
            robot_plan = planner.plan(state, planner.initial_memory(), rng).prediction
        robot = np.asarray(robot_plan.robot_states, dtype=float)
        if robot.shape[0] != self.horizon + 1 or not np.allclose(robot[0], state[ROBOT]):
            raise ValueError("the robot's plan must start at the current state, over the horizon")
        return robot

    def constant_velocity(self, robot: np.ndarray) -> np.ndarray:
        """The robot's states ``(H + 1, 4)`` if it kept its speed and heading (no controls)."""
        still = np.zeros((self.horizon, 2))
        return dynamics.rollout(robot, still, self.model.dt, self.model.robot)
