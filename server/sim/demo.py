"""A short closed-loop run of every scenario: both agents follow their default routes."""

from __future__ import annotations

from typing import Any

import numpy as np

from server.sim import controllers, scenarios
from server.sim.agents import HUMAN, ROBOT
from server.sim.outcome import measure
from server.sim.rollout import simulate


def run_demo(seed: int = 0) -> list[dict[str, Any]]:
    """One interaction per registered scenario, robot cruising, human at a brisk pace."""
    results = []
    for name in scenarios.names():
        sc = scenarios.get(name)
        rng = np.random.default_rng(seed)
        start = sc.sample_initial(rng, 1)
        robot_route, human_route = sc.route("robot"), sc.route("human")
        robot_speed = (
            float(np.hypot(*start[0, ROBOT, 2:]))
            if sc.robot.kind == "point"
            else float(start[0, ROBOT, 3])
        )
        human_speed = 0.9 * sc.human.max_speed

        def robot(
            states: np.ndarray, t: int, sc=sc, route=robot_route, v=robot_speed
        ) -> np.ndarray:
            return controllers.follow_route(states[:, ROBOT], route, v, sc.robot)

        def human(
            states: np.ndarray, t: int, sc=sc, route=human_route, v=human_speed
        ) -> np.ndarray:
            return controllers.follow_route(states[:, HUMAN], route, v, sc.human)

        states, _ = simulate(sc, start, robot, human)
        results.append({"scenario": name, "seed": seed, **measure(sc, states).records()[0]})
    return results
