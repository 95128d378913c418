"""Roundabout: a ring centred at (60, 60); robot enters from the east, human from the south.

Traffic circulates counter-clockwise, so the human, driving from the south
entry towards the north exit, passes the robot's east entry: that merge is
the conflict zone.
"""

from math import pi

from server.sim.geometry import Shape
from server.sim.scenarios.base import LaneMark, arc, register
from server.sim.scenarios.cars import driving_scenario

CENTER = (60.0, 60.0)
R_IN, R_OUT, R_DRIVE = 15.0, 45.0, 30.0

ROUNDABOUT = register(
    "roundabout",
    driving_scenario(
        "roundabout",
        "Roundabout",
        start_low=((106.0, 64.0, pi - 0.02, 3.0), (64.0, 5.0, pi / 2 - 0.02, 3.0)),
        start_high=((112.0, 66.0, pi + 0.02, 4.0), (66.0, 11.0, pi / 2 + 0.02, 4.0)),
        drivable=(
            Shape("annulus", (*CENTER, R_IN, R_OUT)),
            Shape("rect", (50.0, 0.0, 70.0, 20.0)),  # south approach
            Shape("rect", (50.0, 100.0, 70.0, 120.0)),  # north approach
            Shape("rect", (100.0, 50.0, 120.0, 70.0)),  # east approach
            Shape("rect", (0.0, 50.0, 20.0, 70.0)),  # west approach
        ),
        conflict=Shape("rect", (80.0, 50.0, 100.0, 80.0)),
        lane_marks=(
            LaneMark(arc(CENTER, R_DRIVE, 0.0, 360.0, n=72)),
            LaneMark(((60.0, 0.0), (60.0, 16.0))),
            LaneMark(((60.0, 104.0), (60.0, 120.0))),
            LaneMark(((104.0, 60.0), (120.0, 60.0))),
            LaneMark(((0.0, 60.0), (16.0, 60.0))),
        ),
        routes={
            "robot": {
                "east_to_west": ((120.0, 65.0), (100.0, 65.0))
                + arc(CENTER, R_DRIVE, 15.0, 165.0)
                + ((20.0, 65.0), (0.0, 65.0)),
            },
            "human": {
                "south_to_north": ((65.0, 0.0), (65.0, 20.0))
                + arc(CENTER, R_DRIVE, -75.0, 75.0)
                + ((65.0, 100.0), (65.0, 120.0)),
            },
        },
        choices={
            "yield": "Slow down and let the autonomous car enter first",
            "pass": "Keep going and drive past before the autonomous car enters",
        },
    ),
)
