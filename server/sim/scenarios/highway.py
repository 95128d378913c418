"""Two-lane highway: the robot, ahead and slow, may merge in front of the human."""

from math import pi

from server.sim.geometry import Shape
from server.sim.scenarios.base import LaneMark, register
from server.sim.scenarios.cars import driving_scenario

UP = pi / 2

HIGHWAY = register(
    "highway",
    driving_scenario(
        "highway",
        "Highway",
        # Robot around (65, 30) at 1.5 m/s; human behind around (55, 10).
        start_low=((64.0, 27.0, UP - 0.02, 1.3), (54.0, 7.0, UP - 0.02, 3.5)),
        start_high=((66.0, 33.0, UP + 0.02, 1.7), (56.0, 13.0, UP + 0.02, 4.5)),
        drivable=(Shape("rect", (50.0, 0.0, 70.0, 120.0)),),
        robot_ahead=True,
        lane_marks=(
            LaneMark(((50.0, 0.0), (50.0, 120.0)), dashed=False),
            LaneMark(((60.0, 0.0), (60.0, 120.0)), dashed=True),
            LaneMark(((70.0, 0.0), (70.0, 120.0)), dashed=False),
        ),
        routes={
            "robot": {
                "own_lane": ((65.0, 0.0), (65.0, 120.0)),
                "human_lane": ((55.0, 0.0), (55.0, 120.0)),
            },
            "human": {
                "own_lane": ((55.0, 0.0), (55.0, 120.0)),
                "other_lane": ((65.0, 0.0), (65.0, 120.0)),
            },
        },
        choices={
            "yield": "Slow down and stay behind the autonomous car",
            "pass": "Change lanes and pass the autonomous car",
        },
    ),
)
