"""Drone crossing: a person walks across a room, the drone crosses their path orthogonally.

Both are point masses. The person walks along +x through the room's middle,
the drone flies along +y; their paths cross at the room's centre.
"""

from server.sim.agents import AgentSpec
from server.sim.geometry import Shape
from server.sim.scenarios.base import LaneMark, Maneuver, Nominal, Scenario, register
from server.sim.shaped import AgentCosts, ShapedCosts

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
        ground="floor",
        robot_noun="drone",
        world=(10.0, 10.0),
        ppm=60.0,
        dt=0.1,
        steps=70,  # one crossing of the room: 7 s at a walking pace
        clip_steps=20,
        agents=(DRONE_BODY, PERSON_BODY),
        # (x, y, vx, vy): the drone sets off from the bottom wall as the person, from the
        # left wall, walks towards its path; both about 4 m from the crossing. The spread is
        # small: in a room this size a few tenths of a metre or of a m/s decide who crosses first.
        start_low=((4.95, 0.65, 0.0, 0.37), (0.8, 4.95, 0.97, 0.0)),
        start_high=((5.05, 0.75, 0.0, 0.43), (0.9, 5.05, 1.03, 0.0)),
        drivable=(Shape("rect", (0.0, 0.0, 10.0, 10.0)),),
        progress_axis=(1.0, 0.0),
        robot_forward=(0.0, 1.0),
        conflict=Shape("rect", (4.5, 4.5, 5.5, 5.5)),  # where the two paths cross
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
        nominal={"robot": Nominal("cross", 1.2), "human": Nominal("cross")},
        maneuvers={
            "yield": Maneuver(speed=0.0, then_speed=1.5),
            "pass": Maneuver(speed=1.8),
        },
        influence="claim",
        reward_sets={
            # mpc_tello.py: each pays 10 per square metre inside a radius of the other
            # (1.25 m the drone, 1.5 m the person) and is rewarded for its speed across.
            "authors": ShapedCosts(
                robot=AgentCosts(
                    near_radius=1.25,
                    near_weight=10.0,
                    near_power=2.0,
                    speed_axis=(0.0, 1.0),
                    speed_weight=1.0,
                ),
                human=AgentCosts(
                    near_radius=1.5,
                    near_weight=10.0,
                    near_power=2.0,
                    speed_axis=(1.0, 0.0),
                    speed_weight=1.0,
                ),
                source="Multi-GEM stackelberg/icra_influence/user_study/mpc_tello.py",
            )
        },
    ),
)
