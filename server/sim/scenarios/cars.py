"""What the three driving settings share: the car body, the world, the clock, the speeds.

Speeds follow the authors' CARLO scripts (Ian-White-hz/Multi-GEM,
``stackelberg/icra_influence/carlo``), scaled so that the human car's top
speed is ours (8 m/s); their scripts stepped at 1 s with cars of 0.5-1.75
m/s, ours step at 0.1 s. The ratios are what matter: on the highway their
robot could neither stop nor keep up with the human (0.75-1.5 m/s against
0-1.75), so it can nudge in front of the human but not park in its way or
outrun it; at the intersection and the roundabout it could back up (to
-0.75 and -0.5 m/s), which is how a car gives way there.
"""

from typing import Any

from server.sim.agents import AgentSpec
from server.sim.scenarios.base import Scenario

HUMAN_TOP = 8.0  # m/s


def car(min_speed: float, max_speed: float) -> AgentSpec:
    """The authors' 8 m x 4 m car with the given speed bounds (m/s)."""
    return AgentSpec(
        kind="car", length=8.0, width=4.0, min_speed=min_speed, max_speed=max_speed,
        max_steer=0.6, min_accel=-4.0, max_accel=2.5,
    )  # fmt: skip


HUMAN_CAR = car(0.0, HUMAN_TOP)

# Each setting's module gives its robot's speed bounds (from the authors' ratios to the
# human's top speed) and the authors' human top speed there, which shaped costs scale our
# speeds by (see server.sim.shaped); nothing here is keyed by a setting's name.


def speed_scale(authors_human_top: float) -> float:
    """The authors' speeds over ours, for a setting where their human's top speed was
    ``authors_human_top`` (m/s): what shaped costs multiply speeds by."""
    return authors_human_top / HUMAN_TOP


def authors_near(radius: float, weight: float) -> dict[str, float]:
    """The authors' proximity term: ``weight`` per second per metre inside ``radius``."""
    return {"near_radius": radius, "near_weight": weight, "near_power": 1.0}


WORLD = (120.0, 120.0)
PPM = 5.0
DT = 0.1
STEPS = 100  # a 10 s interaction at the 10 Hz control rate
CLIP_STEPS = 30  # the online clip shows its first 3 s

# Target speeds of the human's candidate manoeuvres (m/s): from a stop (yield) to flat out.
HUMAN_SPEEDS = (0.0, 1.0, 2.0, 3.5, 5.0, 6.5, 8.0)


def robot_speeds(spec: AgentSpec, n: int = 7) -> tuple[float, ...]:
    """Target speeds of the robot's candidates, evenly over its bounds (0 among them when
    it can stop)."""
    speeds = {round(float(v), 2) for v in _linspace(spec.min_speed, spec.max_speed, n)}
    if spec.min_speed < 0 < spec.max_speed:
        speeds.add(0.0)
    return tuple(sorted(speeds))


def _linspace(lo: float, hi: float, n: int) -> list[float]:
    return [lo + (hi - lo) * i / (n - 1) for i in range(n)]


def driving_scenario(
    name: str, title: str, robot_speeds_ms: tuple[float, float], **fields: Any
) -> Scenario:
    """A driving setting with the shared world, car bodies, timing and manoeuvre speeds;
    the robot's car has speed bounds ``robot_speeds_ms`` (m/s)."""
    robot = car(*robot_speeds_ms)
    return Scenario(
        name=name, title=title, reward="driving", world=WORLD, ppm=PPM, dt=DT, steps=STEPS,
        clip_steps=CLIP_STEPS, agents=(robot, HUMAN_CAR),
        maneuver_speeds={"robot": robot_speeds(robot), "human": HUMAN_SPEEDS}, **fields,
    )  # fmt: skip
