"""Four-way intersection: robot eastbound, human northbound; first in goes first.

Both reach the crossing at about the same time. The robot's influence attempt
is to claim it (edge forward so that it would enter first); the human either
waits for it (yield) or drives through first (pass).
"""

from math import pi

from server.sim.geometry import Shape
from server.sim.scenarios.base import LaneMark, Maneuver, Nominal, register
from server.sim.scenarios.cars import authors_near, driving_scenario, speed_scale
from server.sim.shaped import AgentCosts, ShapedCosts

# The authors' intersection robot drove -0.75..0.75 of their human's 0.75 m/s: it may
# back up, which is how a car gives way here.
ROBOT_SPEEDS = (-8.0, 8.0)  # m/s
AUTHORS_HUMAN_TOP = 0.75  # m/s, the authors' human top speed here

INTERSECTION = register(
    "intersection",
    driving_scenario(
        "intersection",
        "Intersection",
        ROBOT_SPEEDS,
        # Robot eastbound along y = 55, human northbound along x = 65, each ~20-25 m
        # from the crossing, so that the choice comes before either has reached it.
        start_low=((23.0, 54.0, -0.02, 2.5), (64.0, 20.0, pi / 2 - 0.02, 4.6)),
        start_high=((27.0, 56.0, 0.02, 3.5), (66.0, 24.0, pi / 2 + 0.02, 5.4)),
        # The drivable region is the cross of two roads; the four corner blocks are off road.
        drivable=(Shape("rect", (50.0, 0.0, 70.0, 120.0)), Shape("rect", (0.0, 50.0, 120.0, 70.0))),
        # Where the two lanes in use cross: whoever enters it first went first.
        conflict=Shape("rect", (60.0, 50.0, 70.0, 60.0)),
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
        nominal={"robot": Nominal("east", 8.0), "human": Nominal("north")},
        maneuvers={
            "yield": Maneuver(speed=0.0, then_speed=6.0),
            "pass": Maneuver(speed=8.0),
        },
        influence="claim",
        choices={
            "yield": "Wait for the autonomous car to cross first",
            "pass": "Drive through the intersection before the autonomous car",
        },
        default_rewards="authors",  # see README, "Real interactions": the audit chose it
        reward_sets={
            # mpc_intersection.py: the robot pays 100 a metre inside 10 m of the human and is
            # rewarded for its speed east; the human pays a metre inside 30 m of the robot
            # and is rewarded for its speed north.
            "authors": ShapedCosts(
                robot=AgentCosts(
                    **authors_near(10.0, 100.0),
                    speed_axis=(1.0, 0.0),
                    speed_weight=1.0,
                    speed_scale=speed_scale(AUTHORS_HUMAN_TOP),
                ),
                human=AgentCosts(
                    **authors_near(30.0, 1.0),
                    speed_axis=(0.0, 1.0),
                    speed_weight=1.0,
                    speed_scale=speed_scale(AUTHORS_HUMAN_TOP),
                ),
                source="Multi-GEM stackelberg/icra_influence/carlo/mpc_intersection.py",
            )
        },
    ),
)
