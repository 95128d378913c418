"""Scenarios as data: seeded sampling, the robot-ahead rule, JSON round trips, the registry."""

import dataclasses
import itertools
import json
import subprocess
import sys

import numpy as np
import pytest

from server.registry import UnknownName
from server.sim import scenarios
from server.sim.agents import HUMAN, ROBOT
from server.sim.scenarios.base import Scenario
from server.sim.world import on_road

ALL = scenarios.names()


def test_the_package_registers_the_four_settings_its_modules_hold():
    # In a fresh interpreter: this one also holds what test modules registered.
    out = subprocess.run(
        [sys.executable, "-c", "from server.sim import scenarios; print(scenarios.names())"],
        capture_output=True, text=True, check=True,
    ).stdout  # fmt: skip
    assert out.strip() == str(["drone", "highway", "intersection", "roundabout"])


@pytest.mark.parametrize("name", ALL)
def test_geometry_json_round_trips(name):
    sc = scenarios.get(name)
    text = sc.to_json()
    again = Scenario.from_json(text)
    assert again == sc
    assert json.loads(again.to_json()) == json.loads(text)


@pytest.mark.parametrize("name", ALL)
def test_same_seed_same_initial_states_and_batch_equals_singles(name):
    sc = scenarios.get(name)
    a = sc.sample_initial(np.random.default_rng(42), 50)
    b = sc.sample_initial(np.random.default_rng(42), 50)
    np.testing.assert_array_equal(a, b)
    rng = np.random.default_rng(42)
    singles = np.stack([sc.sample_initial(rng) for _ in range(50)])
    np.testing.assert_array_equal(a, singles)
    assert not np.array_equal(a, sc.sample_initial(np.random.default_rng(43), 50))
    lo, hi = np.asarray(sc.start_low), np.asarray(sc.start_high)
    assert np.all((a >= lo) & (a <= hi))


@pytest.mark.parametrize("name", ALL)
def test_every_start_is_on_the_road(name):
    sc = scenarios.get(name)
    starts = sc.sample_initial(np.random.default_rng(0), 2000)
    assert on_road(sc, starts[:, ROBOT]).all()
    assert on_road(sc, starts[:, HUMAN]).all()


def test_highway_robot_always_starts_ahead_of_the_human():
    sc = scenarios.get("highway")
    starts = sc.sample_initial(np.random.default_rng(1), 10_000)
    assert np.all(starts[:, ROBOT, 1] > starts[:, HUMAN, 1])
    # Robot ahead in its own lane, human behind in the other lane and faster: it closes in.
    assert np.all(np.abs(starts[:, ROBOT, 0] - 65) <= 1) and np.all(
        np.abs(starts[:, HUMAN, 0] - 55) <= 1
    )
    assert np.all(starts[:, HUMAN, 3] > starts[:, ROBOT, 3] + 2)
    # Within the robot's speed bounds, so the sampled start is a state the car can be in.
    assert np.all(
        (starts[:, ROBOT, 3] >= sc.robot.min_speed) & (starts[:, ROBOT, 3] <= sc.robot.max_speed)
    )


def test_ranges_that_break_robot_ahead_are_refused():
    sc = scenarios.get("highway")
    low = (sc.start_low[0], (54.0, 7.0, 1.5, 3.5))
    high = (sc.start_high[0], (56.0, 40.0, 1.6, 4.5))
    with pytest.raises(ValueError, match="robot ahead"):
        dataclasses.replace(sc, start_low=low, start_high=high)


def test_registry_refuses_conflicts_and_names_what_it_has():
    sc = scenarios.get("highway")
    with pytest.raises(ValueError, match="already registered"):
        scenarios.register("highway", dataclasses.replace(sc, title="Other"))
    with pytest.raises(ValueError, match="named"):
        scenarios.register("merge", sc)
    with pytest.raises(UnknownName, match=r"registered: .*highway"):
        scenarios.get("merge")
    with pytest.raises(ValueError, match="unknown scenario fields"):
        Scenario.from_dict({**sc.to_dict(), "lanes": 3})


@pytest.mark.parametrize("name", ["highway", "intersection", "roundabout"])
def test_default_routes_stay_on_the_road(name):
    sc = scenarios.get(name)
    for agent, routes in sc.routes.items():
        for route_name, line in routes.items():
            pts = np.asarray(line)
            # Densely resample each polyline and check every point.
            dense = np.concatenate([np.linspace(a, b, 50) for a, b in itertools.pairwise(pts)])
            assert on_road(sc, dense).all(), f"{name} {agent} {route_name}"
