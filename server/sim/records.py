"""What one simulated interaction leaves behind: the record a trial row and a trajectory
row are stored from. It lives at the bottom of the layers so the store can keep it
without importing the humans that produce it."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any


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
