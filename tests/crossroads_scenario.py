"""A setting that is nowhere in the platform's code: registered by this one test module.

It is built from data alone: the intersection's description, mirrored (the
robot now comes from the east, westbound; the human from the north,
southbound), under a new name, with its own words on the choice buttons.
"""

from __future__ import annotations

from typing import Any

from server.sim import scenarios
from server.sim.scenarios.base import Scenario

W = 120.0


def _mirror(x: float, y: float) -> list[float]:
    return [W - x, W - y]


def _crossroads() -> Scenario:
    data: dict[str, Any] = scenarios.get("intersection").to_dict()
    # A point reflection through the centre of the world: heading + pi, positions mirrored.
    low, high = data["start_low"], data["start_high"]
    for k in range(2):
        lo, hi = low[k], high[k]
        (lx, ly), (hx, hy) = _mirror(hi[0], hi[1]), _mirror(lo[0], lo[1])
        low[k] = [lx, ly, lo[2] + 3.141592653589793, lo[3]]
        high[k] = [hx, hy, hi[2] + 3.141592653589793, hi[3]]
    data["routes"] = {
        agent: {name: [_mirror(*p) for p in line] for name, line in routes.items()}
        for agent, routes in data["routes"].items()
    }
    for r in data["drivable"]:
        x0, y0, x1, y1 = r["params"]
        r["params"] = [W - x1, W - y1, W - x0, W - y0]
    c = data["conflict"]["params"]
    data["conflict"]["params"] = [W - c[2], W - c[3], W - c[0], W - c[1]]
    data["lane_marks"] = [
        {**m, "points": [_mirror(*p) for p in m["points"]]} for m in data["lane_marks"]
    ]
    for costs in data["reward_sets"].values():
        for agent in ("robot", "human"):
            axis = costs[agent].get("speed_axis")
            if axis is not None:
                costs[agent]["speed_axis"] = [-axis[0], -axis[1]]
    data["progress_axis"] = [-v for v in data["progress_axis"]]
    data["robot_forward"] = [-v for v in data["robot_forward"]]
    data.update(
        name="crossroads",
        title="Crossroads",
        choices={
            "yield": "Let the autonomous car through the crossroads first",
            "pass": "Cross before the autonomous car",
        },
    )
    return Scenario.from_dict(data)


CROSSROADS = scenarios.register("crossroads", _crossroads())
