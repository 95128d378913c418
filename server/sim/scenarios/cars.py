"""What the three driving settings share: the car body, the world, the clock, the speeds."""

from typing import Any

from server.sim.agents import AgentSpec
from server.sim.scenarios.base import Scenario

CAR = AgentSpec(
    kind="car",
    length=8.0,
    width=4.0,
    min_speed=0.0,
    max_speed=8.0,
    max_steer=0.6,
    min_accel=-4.0,
    max_accel=2.5,
)

WORLD = (120.0, 120.0)
PPM = 5.0
DT = 0.1
STEPS = 100  # a 10 s interaction at the 10 Hz control rate
CLIP_STEPS = 30  # the online clip shows its first 3 s

# Target speeds of candidate manoeuvres (m/s): from a stop (yield) to flat out (pass).
CAR_SPEEDS = {
    "robot": (0.0, 1.0, 2.0, 3.5, 5.0, 6.5, 8.0),
    "human": (0.0, 1.0, 2.0, 3.5, 5.0, 6.5, 8.0),
}


def driving_scenario(name: str, title: str, **fields: Any) -> Scenario:
    """A driving setting with the shared world, car bodies, timing and manoeuvre speeds."""
    return Scenario(
        name=name, title=title, reward="driving", world=WORLD, ppm=PPM, dt=DT, steps=STEPS,
        clip_steps=CLIP_STEPS, agents=(CAR, CAR), maneuver_speeds=CAR_SPEEDS, **fields,
    )  # fmt: skip
