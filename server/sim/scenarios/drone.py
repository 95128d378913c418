"""Drone crossing: a person walks across a room, the drone crosses their path orthogonally.

Both are point masses. The person walks along +x through the room's middle,
the drone flies along +y; their paths cross at the room's centre.
"""

from server.sim.agents import AgentSpec
from server.sim.geometry import Shape
from server.sim.scenarios.base import LaneMark, Scenario, register

DRONE_BODY = AgentSpec(
    kind="point", length=0.7, width=0.7, min_speed=0.0, max_speed=1.5,
    max_steer=0.0, min_accel=0.0, max_accel=2.0,
)  # fmt: skip
PERSON_BODY = AgentSpec(
    kind="point", length=0.6, width=0.6, min_speed=0.0, max_speed=1.8,
    max_steer=0.0, min_accel=0.0, max_accel=2.0,
)  # fmt: skip

DRONE = register(
    "drone",
    Scenario(
        name="drone",
        title="Drone crossing",
        reward="drone",
        world=(10.0, 10.0),
        ppm=60.0,
        dt=0.1,
        steps=100,
        clip_steps=30,
        agents=(DRONE_BODY, PERSON_BODY),
        # (x, y, vx, vy): drone from the bottom wall flying up, person from the left wall.
        start_low=((4.8, 0.8, 0.0, 0.8), (0.8, 4.8, 0.8, 0.0)),
        start_high=((5.2, 1.2, 0.0, 1.2), (1.2, 5.2, 1.2, 0.0)),
        drivable=(Shape("rect", (0.0, 0.0, 10.0, 10.0)),),
        progress_axis=(1.0, 0.0),
        robot_forward=(0.0, 1.0),
        conflict=Shape("rect", (4.0, 4.0, 6.0, 6.0)),
        lane_marks=(
            LaneMark(((0.0, 5.0), (10.0, 5.0))),
            LaneMark(((5.0, 0.0), (5.0, 10.0))),
        ),
        routes={
            "robot": {"cross": ((5.0, 0.0), (5.0, 10.0))},
            "human": {"cross": ((0.0, 5.0), (10.0, 5.0))},
        },
        # The drone may back off along its path (negative speeds): that is how it yields.
        maneuver_speeds={
            "robot": (-0.8, -0.4, 0.0, 0.4, 0.8, 1.2, 1.5),
            "human": (0.0, 0.3, 0.6, 0.9, 1.2, 1.5, 1.8),
        },
        choices={
            "yield": "Stop and let the drone cross first",
            "pass": "Keep walking and cross before the drone",
        },
    ),
)
