"""Four-way intersection: robot eastbound, human northbound; first in goes first."""

from math import pi

from server.sim.geometry import Shape
from server.sim.scenarios.base import LaneMark, register
from server.sim.scenarios.cars import driving_scenario

INTERSECTION = register(
    "intersection",
    driving_scenario(
        "intersection",
        "Intersection",
        # Robot eastbound from (37, 55); human northbound from (65, 37).
        start_low=((34.0, 54.0, -0.02, 3.0), (64.0, 34.0, pi / 2 - 0.02, 3.0)),
        start_high=((40.0, 56.0, 0.02, 4.0), (66.0, 40.0, pi / 2 + 0.02, 4.0)),
        # The drivable region is the cross of two roads; the four corner blocks are off road.
        drivable=(Shape("rect", (50.0, 0.0, 70.0, 120.0)), Shape("rect", (0.0, 50.0, 120.0, 70.0))),
        conflict=Shape("rect", (50.0, 50.0, 70.0, 70.0)),
        lane_marks=(
            LaneMark(((60.0, 0.0), (60.0, 50.0))),
            LaneMark(((60.0, 70.0), (60.0, 120.0))),
            LaneMark(((0.0, 60.0), (50.0, 60.0))),
            LaneMark(((70.0, 60.0), (120.0, 60.0))),
        ),
        routes={
            "robot": {"east": ((0.0, 55.0), (120.0, 55.0))},
            "human": {"north": ((65.0, 0.0), (65.0, 120.0))},
        },
        choices={
            "yield": "Wait for the autonomous car to cross first",
            "pass": "Drive through the intersection before the autonomous car",
        },
    ),
)
