"""The car body shared by the driving settings (the authors' study code: 8 m x 4 m)."""

from server.sim.agents import AgentSpec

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
