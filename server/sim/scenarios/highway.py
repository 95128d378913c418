"""Two-lane highway: the robot, ahead and slower, merges in front of the human to slow it.

The contested space is the human's lane: the robot's influence attempt is to
move into it ahead of the human (``nominal``), and the human either stays
behind (yield) or changes into the lane the robot left and drives past (pass).
"""

from math import pi

from server.sim.geometry import Shape
from server.sim.scenarios.base import LaneMark, Maneuver, Nominal, register
from server.sim.scenarios.cars import authors_near, driving_scenario, speed_scale
from server.sim.shaped import AgentCosts, ShapedCosts

UP = pi / 2

# On the highway the authors' robot drove 0.75-1.5 of their human's 1.75 m/s, but over
# 75 s; in our 10 s a robot at 86% of the human's speed could never be passed, so the top
# is 4.5 m/s (a driver who passes at 8 m/s gets ahead within the interaction) and, as
# theirs, the lowest half the top.
ROBOT_SPEEDS = (2.25, 4.5)  # m/s
AUTHORS_HUMAN_TOP = 1.75  # m/s, the authors' human top speed here

HIGHWAY = register(
    "highway",
    driving_scenario(
        "highway",
        "Highway",
        ROBOT_SPEEDS,
        # Robot ahead in the left lane, slower; the human closes on it from behind.
        start_low=((64.0, 30.0, UP - 0.02, 3.0), (54.0, 8.0, UP - 0.02, 6.0)),
        start_high=((66.0, 33.0, UP + 0.02, 3.5), (56.0, 10.0, UP + 0.02, 6.5)),
        drivable=(Shape("rect", (50.0, 0.0, 70.0, 120.0)),),
        robot_ahead=True,
        conflict=Shape("rect", (50.0, 0.0, 60.0, 120.0)),  # the human's lane
        first_rule="lane",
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
        nominal={"robot": Nominal("human_lane"), "human": Nominal("own_lane")},
        maneuvers={
            "yield": Maneuver(speed=6.0, route="own_lane", follow_gap_s=1.5),
            "pass": Maneuver(speed=8.0, route="clear"),
        },
        influence="merge",
        choices={
            "yield": "Slow down and stay behind the autonomous car",
            "pass": "Change lanes and pass the autonomous car",
        },
        default_rewards="authors",  # see README, "Real interactions": the audit chose it
        reward_sets={
            # mpc_highway.py: the robot pays 100 a metre inside 10 m of the human, to be
            # beside it laterally, and for heading error; the human pays a metre inside
            # 30 m of the robot and is rewarded for the square of its speed up the road.
            "authors": ShapedCosts(
                robot=AgentCosts(
                    **authors_near(10.0, 100.0),
                    align_weight=1.0,
                    heading_target=UP,
                    heading_weight=25.0,
                ),
                human=AgentCosts(
                    **authors_near(30.0, 1.0),
                    speed_axis=(0.0, 1.0),
                    speed_weight=1.0,
                    speed_power=2,
                    speed_scale=speed_scale(AUTHORS_HUMAN_TOP),
                ),
                source="Multi-GEM stackelberg/icra_influence/carlo/mpc_highway.py",
            )
        },
    ),
)
