"""SYNTHETIC driving data, clearly labelled: the default training set for the cloned humans.

Until a study has real in-person driving logs, the Behavior Cloning humans
are trained on drivers simulated here: each interaction a synthetic driver
cruises through the clip and then yields or passes (the online trial's
manoeuvres, with their last-moment response) with driver-to-driver
variation in gains and control noise. The
"first 4" drivers yield in 75% of their interactions and the "last 4"
drivers in 20%, mirroring the paper's finding that people yield less once
they have learned the robot. Nothing here is data from people.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from server.humans.base import Memory, Moment, Response, SimulatedHuman
from server.humans.scripted import ScriptedHuman
from server.planners.stackelberg import StackelbergPlanner
from server.sim import scenarios
from server.sim.agents import HUMAN
from server.sim.controllers import follow_route

YIELD_SHARE = {"first4": 0.75, "last4": 0.20}
NOISE = np.array([0.02, 0.25])  # steering (rad), acceleration (m/s^2), per step


class ScriptedDriver(SimulatedHuman):
    """Yields or passes each interaction (drawn at its start), with noisy controls."""

    name = "scripted"

    def __init__(self, scenario, yield_share: float, gain: float = 1.0) -> None:  # type: ignore[no-untyped-def]
        super().__init__(scenario)
        self.yield_share, self.gain = yield_share, gain

    def act(
        self, now: Moment, memory: Memory, rng: np.random.Generator
    ) -> tuple[np.ndarray, Memory]:
        sc, state, t = self.scenario, now.state, now.t
        if t == 0:
            choice = "yield" if rng.random() < self.yield_share else "pass"
            memory = {**memory, "choice": choice, "cruise": float(state[HUMAN, 3])}
        if t < sc.clip_steps:  # as in an online trial: cruise through the clip, then choose
            route = sc.route("human", sc.nominal["human"].route)
            u = follow_route(state[None, HUMAN], route, memory["cruise"], sc.human)[0]
        else:
            if t == sc.clip_steps:
                self.driver = ScriptedHuman(sc, memory["choice"], state)
            u = self.driver.control(state, (t - sc.clip_steps) * sc.dt)
        return u * [1.0, self.gain] + rng.normal(0.0, NOISE), memory

    def respond(self, *args, **kwargs) -> Response:  # type: ignore[no-untyped-def]
        raise NotImplementedError("scripted drivers only drive")


def generate(kind: str, drivers: int = 12, interactions: int = 4, seed: int = 0) -> pd.DataFrame:
    """Synthetic highway driving beside the Stackelberg robot: one row per control step."""
    if kind not in YIELD_SHARE:
        raise ValueError(f"kind must be one of {list(YIELD_SHARE)}")
    sc = scenarios.get("highway")
    from server.humans.episode import run  # here: episode imports nothing of ours back

    rows = []
    root = np.random.SeedSequence([seed, list(YIELD_SHARE).index(kind)])
    for d, child in enumerate(root.spawn(drivers)):
        rng = np.random.default_rng(child)
        driver = ScriptedDriver(sc, YIELD_SHARE[kind], gain=float(rng.uniform(0.7, 1.3)))
        planner = StackelbergPlanner(sc)
        p_mem, h_mem = planner.initial_memory(), driver.initial_memory()
        for i in range(interactions):
            start = sc.sample_initial(rng)
            ep = run(sc, start, planner, p_mem, rng, driver, h_mem, rng)
            p_mem, h_mem = ep.robot_memory_after, ep.human_memory_after
            s, u = ep.states[:-1], ep.controls[:, HUMAN]
            rows.append(
                pd.DataFrame(
                    {
                        "driver": d,
                        "interaction": i + 1,
                        "step": np.arange(len(u)),
                        "robot_x": s[:, 0, 0],
                        "robot_y": s[:, 0, 1],
                        "robot_heading": s[:, 0, 2],
                        "robot_speed": s[:, 0, 3],
                        "human_x": s[:, 1, 0],
                        "human_y": s[:, 1, 1],
                        "human_heading": s[:, 1, 2],
                        "human_speed": s[:, 1, 3],
                        "steer": u[:, 0],
                        "accel": u[:, 1],
                    }
                )
            )
    return pd.concat(rows, ignore_index=True).round(6)


def states_and_controls(frame: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    """Joint states ``(N, 2, 4)`` and human controls ``(N, 2)`` from a synthetic frame."""
    cols = ["x", "y", "heading", "speed"]
    robot = frame[[f"robot_{c}" for c in cols]].to_numpy(float)
    human = frame[[f"human_{c}" for c in cols]].to_numpy(float)
    return np.stack([robot, human], axis=1), frame[["steer", "accel"]].to_numpy(float)
