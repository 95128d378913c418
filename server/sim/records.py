"""What one simulated interaction leaves behind: the record a trial row and a trajectory
row are stored from. It lives at the bottom of the layers so the store can keep it
without importing the humans that produce it."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from server.sim.episode import Episode
from server.sim.outcome import points
from server.sim.scenarios.base import Scenario


@dataclass(frozen=True)
class Interaction:
    """One simulated interaction of a robot with a simulated human."""

    robot: str
    human: str
    number: int  # from 1
    seed: int
    states: list[Any]  # (T + 1, 2, 4), rounded
    controls: list[Any]  # (T, 2, 2)
    metrics: dict[str, Any]
    robot_memory: dict[str, Any]  # after the interaction (the parts worth keeping)
    human_memory: dict[str, Any]
    setting: str = "highway"

    def episode(self, sc: Scenario) -> Episode:
        """The episode this record keeps (its states rounded as stored), scored in ``sc``."""
        return Episode(
            states=np.asarray(self.states, dtype=float),
            controls=np.asarray(self.controls, dtype=float),
            metrics=self.metrics, points=points(self.metrics, sc.dt),
            robot_memory_after=self.robot_memory, human_memory_after=self.human_memory,
        )  # fmt: skip
