"""The authors' "Belief Entropy" drone as their study code runs it: a random switch.

The paper describes its Belief Entropy drone by eq. (M4). The drone of the
authors' study code (Ian-White-hz/Multi-GEM, ``user_study/tello_control.py``
and ``mpc_tello.py``) optimises no entropy (that term is commented out):
at each crossing it draws its yield radius, 0 with probability .75 and
otherwise the Stackelberg drone's 1.25 m, and plans as the Stackelberg drone
with that radius. So each crossing it either keeps its distance exactly as
the Stackelberg robot does or presses on, avoiding only actual contact.

Here (``belief-entropy-authors``) each interaction draws, from the planner's
own generator at its first plan, whether it presses on
(``authors_press_probability``, .75). Holding back is the Stackelberg robot
itself; pressing on is the same robot without its coordination beyond
contact: no safety margin (``collision_margin`` 0), and under a shaped reward
set no near term, with eq. (U1)'s -10 a step of actual contact instead. What
it drew is kept in its memory (``pressing``) for the interaction.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from server.planners.candidates import Candidates
from server.planners.config import PlannerConfig
from server.planners.stackelberg import Memory, Pairs, Plan, StackelbergPlanner
from server.sim.rewards import COLLISION_ROBOT
from server.sim.scenarios.base import Scenario


class _PressingOn(StackelbergPlanner):
    """The Stackelberg robot that keeps no distance: contact is all it avoids."""

    def __init__(self, scenario: Scenario, config: PlannerConfig) -> None:
        super().__init__(scenario, dataclasses.replace(config, collision_margin=0.0))
        if self.costs is not None:
            robot = dataclasses.replace(self.costs.robot, near_weight=0.0)
            self.costs = dataclasses.replace(self.costs, robot=robot)

    def score(self, robot_states: np.ndarray, human: Candidates) -> Pairs:
        pairs = super().score(robot_states, human)
        if self.costs is None:  # the paper's rewards charge contact already
            return pairs
        ro = pairs.rollout
        charged = ro.robot_reward - COLLISION_ROBOT * ro.collision
        return Pairs(dataclasses.replace(ro, robot_reward=charged), pairs.robot_off_road)


class AuthorsSwitchPlanner(StackelbergPlanner):
    name = "belief-entropy-authors"

    def __init__(self, scenario: Scenario, config: PlannerConfig | None = None) -> None:
        super().__init__(scenario, config)
        self.pressing_on = _PressingOn(scenario, self.config)

    def initial_memory(self) -> Memory:
        return {**super().initial_memory(), "pressing": None}

    def end_interaction(self, memory: Memory, states: np.ndarray) -> Memory:
        return {**super().end_interaction(memory, states), "pressing": None}

    def plan_batch(
        self,
        states: np.ndarray,
        memories: list[Memory],
        rngs: list[np.random.Generator],
        advance: int = 1,
        human_delays: tuple[int, ...] = (),
    ) -> list[Plan]:
        """Each world drawn once per interaction, then planned by the robot it drew."""
        p = self.config.authors_press_probability
        mems = [
            m if m.get("pressing") is not None else {**m, "pressing": bool(g.random() < p)}
            for m, g in zip(memories, rngs, strict=True)
        ]
        states = np.asarray(states, dtype=float)
        plans: list[Plan | None] = [None] * len(mems)
        for planner, pressing in ((self, False), (self.pressing_on, True)):
            worlds = [w for w, m in enumerate(mems) if m["pressing"] is pressing]
            if not worlds:
                continue
            solve = super().plan_batch if planner is self else planner.plan_batch
            made = solve(
                states[worlds],
                [mems[w] for w in worlds],
                [rngs[w] for w in worlds],
                advance,
                human_delays,
            )
            for w, plan in zip(worlds, made, strict=True):
                plans[w] = plan
        return [p for p in plans if p is not None]
