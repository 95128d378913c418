"""Robot planners: Stackelberg (eq. 1) and the paper's three modifications (eqs. 2-5).

``make(name, scenario, config)`` builds one; a new planner is a class with
``plan`` / ``end_interaction`` / ``initial_memory`` that calls ``register``.
"""

from __future__ import annotations

from server.planners.belief_entropy import BeliefEntropyPlanner
from server.planners.config import PlannerConfig
from server.planners.noise import NoisePlanner
from server.planners.stackelberg import Plan, Prediction, StackelbergPlanner, restore_rng
from server.planners.state_entropy import StateEntropyPlanner
from server.sim.scenarios.base import Scenario

_REGISTRY: dict[str, type[StackelbergPlanner]] = {}


def register(name: str, cls: type[StackelbergPlanner]) -> type[StackelbergPlanner]:
    if name in _REGISTRY and _REGISTRY[name] is not cls:
        raise ValueError(f"a different planner is already registered as {name!r}")
    _REGISTRY[name] = cls
    return cls


def names() -> list[str]:
    return list(_REGISTRY)


def make(name: str, scenario: Scenario, config: PlannerConfig | None = None) -> StackelbergPlanner:
    try:
        cls = _REGISTRY[name]
    except KeyError:
        raise KeyError(f"unknown planner {name!r}; registered: {', '.join(names())}") from None
    return cls(scenario, config)


for _cls in (StackelbergPlanner, NoisePlanner, StateEntropyPlanner, BeliefEntropyPlanner):
    register(_cls.name, _cls)

__all__ = [
    "BeliefEntropyPlanner",
    "NoisePlanner",
    "Plan",
    "PlannerConfig",
    "Prediction",
    "StackelbergPlanner",
    "StateEntropyPlanner",
    "make",
    "names",
    "register",
    "restore_rng",
]
