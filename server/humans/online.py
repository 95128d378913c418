"""Simulated humans taking the online study: from a clip's frames to a yield / pass choice.

The page's frames carry each agent's position and heading; speeds are
recovered from consecutive frames. A player keeps one human and its memory
per road setting and learns from each interaction's full frames (the clip
and the outcome) as it would from driving it.
"""

from __future__ import annotations

import random
from typing import Any

import numpy as np

from server import humans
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

    def __init__(self, name: str) -> None:
        humans.get(name)  # an unknown name fails here, as for every registry
        self.name = name
        self.people: dict[str, Any] = {}
        self.memories: dict[str, dict[str, Any]] = {}

    def _person(self, setting: str) -> Any:
        if setting not in self.people:
            self.people[setting] = humans.make(self.name, scenarios.get(setting))
            self.memories[setting] = self.people[setting].initial_memory()
        return self.people[setting]

    def choose(self, clip: dict[str, Any], rng: random.Random) -> str:
        sc = scenarios.get(clip["setting"])
        person = self._person(clip["setting"])
        state = states_from_frames(sc, clip["frames"])[-1]
        gen = np.random.default_rng(rng.randrange(2**32))
        return person.choose(state, self.memories[clip["setting"]], gen, sc.clip_steps)

    def observe(self, clip: dict[str, Any], outcome: dict[str, Any]) -> None:
        sc = scenarios.get(clip["setting"])
        person = self._person(clip["setting"])
        states = states_from_frames(sc, clip["frames"] + outcome["frames"][1:])
        self.memories[clip["setting"]] = person.end_interaction(
            self.memories[clip["setting"]], states
        )
