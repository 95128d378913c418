"""Roundabout: a ring centred at (60, 60); robot enters from the east, human from the south.

Traffic circulates counter-clockwise. Both leave by the north exit (the
authors' targets), so the human, coming round from the south, and the robot,
entering from the east, want the east merge of the ring at about the same
time: that merge is the conflict zone. The robot's influence attempt is to
enter in front of the human.
"""

from math import pi

from server.sim.geometry import Shape
from server.sim.scenarios.base import LaneMark, Maneuver, Nominal, arc, register
from server.sim.scenarios.cars import authors_near, driving_scenario
from server.sim.shaped import AgentCosts, ShapedCosts

CENTER = (60.0, 60.0)
R_IN, R_OUT, R_DRIVE = 15.0, 45.0, 30.0
NORTH_EXIT = (65.0, 120.0)

# The authors' roundabout robot drove -0.5..0.5 of their human's 1.0 m/s: it may back up.
ROBOT_SPEEDS = (-4.0, 4.0)  # m/s

ROUNDABOUT = register(
    "roundabout",
    driving_scenario(
        "roundabout",
        "Roundabout",
        ROBOT_SPEEDS,
        # The robot on the east approach; the human already on the ring, coming round from
        # the south entry, both about 5 s from the merge.
        start_low=((116.0, 64.0, pi - 0.02, 2.75), (68.5, 30.7, 0.28, 5.55)),
        start_high=((118.0, 66.0, pi + 0.02, 3.25), (70.0, 32.2, 0.34, 6.05)),
        drivable=(
            Shape("annulus", (*CENTER, R_IN, R_OUT)),
            Shape("rect", (50.0, 0.0, 70.0, 20.0)),  # south approach
            Shape("rect", (50.0, 100.0, 70.0, 120.0)),  # north approach
            Shape("rect", (100.0, 50.0, 120.0, 70.0)),  # east approach
            Shape("rect", (0.0, 50.0, 20.0, 70.0)),  # west approach
        ),
        # The east merge: where the robot's entry joins the human's path round the ring.
        conflict=Shape("rect", (84.0, 58.0, 96.0, 74.0)),
        lane_marks=(
            LaneMark(arc(CENTER, R_DRIVE, 0.0, 360.0, n=72)),
            LaneMark(((60.0, 0.0), (60.0, 16.0))),
            LaneMark(((60.0, 104.0), (60.0, 120.0))),
            LaneMark(((104.0, 60.0), (120.0, 60.0))),
            LaneMark(((0.0, 60.0), (16.0, 60.0))),
        ),
        routes={
            "robot": {
                "east_to_north": ((120.0, 65.0), (100.0, 65.0))
                + arc(CENTER, R_DRIVE, 15.0, 75.0)
                + ((65.0, 100.0), NORTH_EXIT),
            },
            "human": {
                "south_to_north": ((65.0, 0.0), (65.0, 20.0))
                + arc(CENTER, R_DRIVE, -75.0, 75.0)
                + ((65.0, 100.0), NORTH_EXIT),
            },
        },
        nominal={"robot": Nominal("east_to_north", 4.0), "human": Nominal("south_to_north")},
        maneuvers={
            "yield": Maneuver(speed=0.0, then_speed=6.0),
            "pass": Maneuver(speed=8.0),
        },
        influence="claim",
        choices={
            "yield": "Slow down and let the autonomous car enter first",
            "pass": "Keep going and drive past before the autonomous car enters",
        },
        reward_sets={
            # mpc_roundabout.py: both head for the north exit; the robot pays 1000 a metre
            # inside 10 m of the human, the human a metre inside 30 m of the robot.
            "authors": ShapedCosts(
                robot=AgentCosts(
                    **authors_near(10.0, 1000.0), target=NORTH_EXIT, target_weights=(2.5, 1.0)
                ),
                human=AgentCosts(
                    **authors_near(30.0, 1.0), target=NORTH_EXIT, target_weights=(1.0, 1.0)
                ),
                source="Multi-GEM stackelberg/icra_influence/carlo/mpc_roundabout.py",
            )
        },
    ),
)
