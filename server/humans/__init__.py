"""Simulated humans (section 5), by name: each drives in the simulator and answers online.

``make(name, scenario)`` builds one; ``register(name, factory)`` adds one.
"""

from __future__ import annotations

from collections.abc import Callable

from server.humans.base import SimulatedHuman
from server.humans.belief import BeliefHuman
from server.humans.cloning import ClonedHuman, shipped
from server.humans.memory import MemoryHuman
from server.humans.stackelberg import StackelbergHuman
from server.planners.config import PlannerConfig
from server.registry import Registry
from server.sim.scenarios.base import Scenario

Factory = Callable[[Scenario, PlannerConfig | None], SimulatedHuman]
_REGISTRY: Registry[Factory] = Registry("simulated human")


def register(name: str, factory: Factory) -> Factory:
    return _REGISTRY.register(name, factory)


def get(name: str) -> Factory:
    return _REGISTRY.get(name)


def names() -> list[str]:
    return _REGISTRY.names()


def make(name: str, scenario: Scenario, config: PlannerConfig | None = None) -> SimulatedHuman:
    return _REGISTRY.get(name)(scenario, config)


def _cloned(model: str) -> Factory:
    def factory(scenario: Scenario, config: PlannerConfig | None = None) -> SimulatedHuman:
        human = ClonedHuman(scenario, config, shipped(model))
        human.name = model
        return human

    return factory


register("stackelberg", StackelbergHuman)
register("memory", MemoryHuman)
register("belief", BeliefHuman)
register("bc-first4", _cloned("bc-first4"))
register("bc-last4", _cloned("bc-last4"))
