"""Simulated humans taking the online study: from a clip's frames to a yield / pass choice.

The page's frames carry each agent's position and heading; speeds are
recovered from consecutive frames. A player keeps one human and its memory
per road setting and learns from each interaction's full frames (the clip
and the outcome) and the points the page showed, as it would from driving it.
A player of a population type (``humans.takes_person``) is one person drawn
from the population, the same person in every setting, drawn with the bot's
own generator at its first clip (so the study's data follow from the seed).
"""

from __future__ import annotations

import random
from typing import Any

import numpy as np

from server import humans
from server.humans.population import Person, Population, load
from server.sim import scenarios
from server.sim.scenarios.base import Scenario


def states_from_frames(sc: Scenario, frames: list[Any]) -> np.ndarray:
    """Joint states ``(T, 2, 4)`` from frames of ``[x, y, heading]`` per agent."""
    f = np.asarray(frames, dtype=float)  # (T, 2, 3)
    out = np.zeros((len(f), 2, 4))
    out[:, :, :2] = f[:, :, :2]
    moved = np.diff(f[:, :, :2], axis=0) / sc.dt  # (T - 1, 2, 2)
    moved = np.concatenate([moved, moved[-1:]]) if len(f) > 1 else np.zeros((1, 2, 2))
    for agent, spec in enumerate((sc.robot, sc.human)):
        if spec.kind == "car":
            heading = f[:, agent, 2]
            out[:, agent, 2] = heading
            out[:, agent, 3] = moved[:, agent, 0] * np.cos(heading) + moved[:, agent, 1] * np.sin(
                heading
            )
        else:
            out[:, agent, 2:] = moved[:, agent]
    return out


class Player:
    """One simulated human of type ``name`` answering trial after trial."""

    def __init__(self, name: str, population: Population | None = None) -> None:
        humans.get(name)  # an unknown name fails here, as for every registry
        self.name = name
        self.population = population if humans.takes_person(name) else None
        if humans.takes_person(name) and self.population is None:
            self.population = load()
        self.person: Person | None = None
        self.people: dict[str, Any] = {}
        self.memories: dict[str, dict[str, Any]] = {}

    def _person(self, setting: str, rng: random.Random | None = None) -> Any:
        if setting not in self.people:
            sc = scenarios.get(setting)
            if self.population is not None and self.person is None:
                seed = rng.randrange(2**32) if rng is not None else 0
                self.person = self.population.draw(np.random.default_rng(seed), 1)[0]
            if self.person is not None:
                self.people[setting] = humans.make(self.name, sc, person=self.person)
            else:
                self.people[setting] = humans.make(self.name, sc)
            self.memories[setting] = self.people[setting].initial_memory()
        return self.people[setting]

    def choose(self, clip: dict[str, Any], rng: random.Random) -> str:
        sc = scenarios.get(clip["setting"])
        person = self._person(clip["setting"], rng)
        state = states_from_frames(sc, clip["frames"])[-1]
        gen = np.random.default_rng(rng.randrange(2**32))
        choice, self.memories[clip["setting"]] = person.choose(
            state, self.memories[clip["setting"]], gen, sc.clip_steps
        )
        return choice

    def observe(self, clip: dict[str, Any], outcome: dict[str, Any]) -> None:
        """Learn from the interaction as shown: the clip and the outcome's frames, and the
        points the page displayed."""
        sc = scenarios.get(clip["setting"])
        person = self._person(clip["setting"])
        states = states_from_frames(sc, clip["frames"] + outcome["frames"][1:])
        self.memories[clip["setting"]] = person.end_interaction(
            self.memories[clip["setting"]], states, outcome.get("points")
        )
