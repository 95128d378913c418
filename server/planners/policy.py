"""The robot as a policy in the closed loop (``server.sim.episode``): a planner that
replans every ``stride`` control steps and holds its plan's first action in between,
as the plan itself assumes (``stride`` 1: a fresh plan every step, as live drives do)."""

from __future__ import annotations

from typing import Any

import numpy as np

from server.planners.stackelberg import Plan, StackelbergPlanner


class Replanning:
    """One planner driving ``B`` worlds, each with its own memory and generator."""

    def __init__(
        self,
        planner: StackelbergPlanner,
        memories: list[dict[str, Any]],
        rngs: list[np.random.Generator],
        stride: int | None = None,
        held: np.ndarray | None = None,
        human_delays: tuple[int, ...] = (),
    ) -> None:
        """``held`` ``(B, 2)``: the action being held when the loop starts (mid-interaction);
        ``human_delays``: the human's manoeuvres each plan also carries (``Plan.options``)."""
        self.planner = planner
        self.memories = list(memories)
        self.rngs = rngs
        self.stride = planner.stride if stride is None else stride
        self.held = None if held is None else np.asarray(held, dtype=float)
        self.human_delays = human_delays

    def act(self, states: np.ndarray, t: int) -> tuple[np.ndarray, list[Plan] | None]:
        if t % self.stride == 0 or self.held is None:
            plans = self.planner.plan_batch(
                states, self.memories, self.rngs, self.stride, self.human_delays
            )
            self.memories = [p.memory for p in plans]
            self.held = np.stack([np.asarray(p.actions[0], dtype=float) for p in plans])
            return self.held, plans
        return self.held, None


def act_together(policies: list[Replanning], states: np.ndarray) -> np.ndarray:
    """The controls ``(B, 2)`` of ``B`` one-world policies that replan every step, at their
    states ``(B, 2, 4)``, from one call of the first one's planner.

    Their planners must be alike (one planner, scenario and parameters): a batch plans
    each world exactly as its own ``act`` would (``plan_batch``), at the cost of one call.
    """
    first = policies[0]
    if any(p.stride != 1 or len(p.memories) != 1 for p in policies):
        raise ValueError("acting together is for one-world policies that replan every step")
    plans = first.planner.plan_batch(
        states,
        [p.memories[0] for p in policies],
        [p.rngs[0] for p in policies],
        1,
        first.human_delays,
    )
    for policy, plan in zip(policies, plans, strict=True):
        policy.memories = [plan.memory]
        policy.held = np.asarray(plan.actions[0], dtype=float)[None]
    return np.concatenate([p.held for p in policies if p.held is not None])
