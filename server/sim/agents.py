"""What an agent is: its body, its dynamics model and the bounds on both."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, Literal

ROBOT = 0
HUMAN = 1
AGENTS = ("robot", "human")


@dataclass(frozen=True)
class AgentSpec:
    """Body and bounds of one agent.

    ``kind="car"``: kinematic bicycle, state ``(x, y, heading, speed)``,
    control ``(steering angle, acceleration)``, body an oriented
    ``length`` x ``width`` rectangle centred on ``(x, y)``.

    ``kind="point"``: 2-D point mass, state ``(x, y, vx, vy)``, control
    ``(ax, ay)``, body a disc of diameter ``width`` (``length`` is ignored
    for collisions). ``min_speed`` is unused; ``max_speed`` bounds ``|v|``
    and ``max_accel`` bounds ``|a|``; ``max_steer`` is unused.
    """

    kind: Literal["car", "point"]
    length: float
    width: float
    min_speed: float
    max_speed: float
    max_steer: float
    min_accel: float
    max_accel: float

    def __post_init__(self) -> None:
        if self.kind not in ("car", "point"):
            raise ValueError(f"agent kind must be 'car' or 'point', not {self.kind!r}")
        if self.length <= 0 or self.width <= 0:
            raise ValueError("agent length and width must be positive")
        if self.max_speed < self.min_speed:
            raise ValueError("max_speed must be >= min_speed")
        if self.max_accel < self.min_accel:
            raise ValueError("max_accel must be >= min_accel")

    @property
    def radius(self) -> float:
        """Disc radius of a point-mass body."""
        return self.width / 2.0

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> AgentSpec:
        return cls(**data)
