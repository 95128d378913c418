"""Simulated humans, by name: each drives in the simulator and answers online.

The paper's five (section 5) and the people who learn from outcomes
(``learners``), who are drawn from a population (``population``): one
``Person`` each. ``make(name, scenario, config, person)`` builds one;
``register(name, factory)`` adds one (``takes_person=True`` for a factory that
takes a person).
"""

from __future__ import annotations

from collections.abc import Callable

from server.humans.base import SimulatedHuman
from server.humans.belief import BeliefHuman
from server.humans.cloning import ClonedHuman, shipped
from server.humans.learners import OutcomeLearner, ThresholdLearner
from server.humans.memory import MemoryHuman
from server.humans.population import Person
from server.humans.stackelberg import StackelbergHuman
from server.planners.config import PlannerConfig
from server.registry import Registry
from server.sim.scenarios.base import Scenario

Factory = Callable[..., SimulatedHuman]  # (scenario, config[, person]) -> a human
_REGISTRY: Registry[Factory] = Registry("simulated human")
_PEOPLE: set[str] = set()  # the humans drawn from a population, one Person each


def register(name: str, factory: Factory, takes_person: bool = False) -> Factory:
    registered = _REGISTRY.register(name, factory)
    if takes_person:
        _PEOPLE.add(name)
    return registered


def takes_person(name: str) -> bool:
    """Whether ``name`` is drawn from a population (``make`` takes its ``person``)."""
    _REGISTRY.get(name)  # an unknown name fails here
    return name in _PEOPLE


def get(name: str) -> Factory:
    return _REGISTRY.get(name)


def names() -> list[str]:
    return _REGISTRY.names()


def make(
    name: str, scenario: Scenario, config: PlannerConfig | None = None, person: Person | None = None
) -> SimulatedHuman:
    """A ``name`` human in ``scenario``; ``person`` for one drawn from a population (None: the
    shipped population's typical person)."""
    factory = _REGISTRY.get(name)
    if person is None:
        return factory(scenario, config)
    if name not in _PEOPLE:
        raise ValueError(
            f"{name} is not drawn from a population; only {', '.join(sorted(_PEOPLE))}"
        )
    return factory(scenario, config, person)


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
register("outcome-learner", OutcomeLearner, takes_person=True)
register("threshold-learner", ThresholdLearner, takes_person=True)
