"""Robot planners: Stackelberg (eq. 1) and the paper's three modifications (eqs. 2-5).

``make(name, scenario, config)`` builds one; a new planner is a class with
``plan`` / ``end_interaction`` / ``initial_memory`` that calls ``register``.
"""

from __future__ import annotations

from server.planners.authors_switch import AuthorsSwitchPlanner
from server.planners.belief_entropy import BeliefEntropyPlanner
from server.planners.config import PlannerConfig
from server.planners.noise import NoisePlanner
from server.planners.stackelberg import Plan, Prediction, StackelbergPlanner, restore_rng
from server.planners.state_entropy import StateEntropyPlanner
from server.registry import Registry
from server.sim.scenarios.base import Scenario

_REGISTRY: Registry[type[StackelbergPlanner]] = Registry("planner")


def register(name: str, cls: type[StackelbergPlanner]) -> type[StackelbergPlanner]:
    return _REGISTRY.register(name, cls)


def get(name: str) -> type[StackelbergPlanner]:
    return _REGISTRY.get(name)


def names() -> list[str]:
    return _REGISTRY.names()


def make(name: str, scenario: Scenario, config: PlannerConfig | None = None) -> StackelbergPlanner:
    return _REGISTRY.get(name)(scenario, config)


for _cls in (
    StackelbergPlanner, NoisePlanner, StateEntropyPlanner, BeliefEntropyPlanner,
    AuthorsSwitchPlanner,
):  # fmt: skip
    register(_cls.name, _cls)

__all__ = [
    "AuthorsSwitchPlanner",
    "BeliefEntropyPlanner",
    "NoisePlanner",
    "Plan",
    "PlannerConfig",
    "Prediction",
    "StackelbergPlanner",
    "StateEntropyPlanner",
    "get",
    "make",
    "names",
    "register",
    "restore_rng",
]
