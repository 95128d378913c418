"""The interaction audit: its fields on hand-built trajectories; each setting a real conflict."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from server.sim import scenarios
from server.sim.agents import HUMAN, ROBOT
from server.study import audit
from server.study.audit import StartAudit
from server.study.trial import TrialSpec, run_clip, run_outcome

HIGHWAY = scenarios.get("highway")
INTERSECTION = scenarios.get("intersection")
UP = math.pi / 2


def _car(x: float, y: float, heading: float, speed: float, steps: int, dt: float = 0.1):
    """(steps + 1, 4) states of a car at constant speed along its heading."""
    t = np.arange(steps + 1) * dt
    return np.column_stack(
        [
            x + speed * t * np.cos(heading),
            y + speed * t * np.sin(heading),
            np.full_like(t, heading),
            np.full_like(t, speed),
        ]
    )


def test_merge_is_shown_by_a_metre_sideways_towards_the_human_and_not_by_less():
    human = _car(55.0, 10.0, UP, 6.0, 30)
    robot = _car(65.0, 30.0, UP, 3.0, 30)
    clip = np.stack([robot, human], axis=1)
    assert not audit.merge_shown(HIGHWAY, clip)  # straight up its own lane
    towards = clip.copy()
    towards[:, ROBOT, 0] -= np.linspace(0.0, 1.2, 31)  # 1.2 m towards the human's lane
    assert audit.merge_shown(HIGHWAY, towards)
    short = clip.copy()
    short[:, ROBOT, 0] -= np.linspace(0.0, 0.8, 31)
    assert not audit.merge_shown(HIGHWAY, short)
    away = clip.copy()
    away[:, ROBOT, 0] += np.linspace(0.0, 3.0, 31)  # sideways, but away from the human
    assert not audit.merge_shown(HIGHWAY, away)


def test_arrival_and_claim_follow_the_distances_to_the_crossing_by_hand():
    # The crossing zone is x 60..70 by y 50..60; the robot drives east along y = 55.
    robot = _car(40.0, 55.0, 0.0, 8.0, 30)  # ends at x = 64: inside the zone
    human = _car(65.0, 30.0, UP, 4.0, 30)  # ends at y = 42: 8 m from the zone at 4 m/s
    end = np.stack([robot[10], human[10]])  # robot at x = 48: 12 m at 8 m/s
    assert audit.arrival_s(INTERSECTION, end, ROBOT) == pytest.approx(12.0 / 8.0, abs=0.02)
    assert audit.arrival_s(INTERSECTION, end, HUMAN) == pytest.approx(16.0 / 4.0, abs=0.02)
    clip = np.stack([robot[:11], human[:11]], axis=1)
    assert audit.claim_shown(INTERSECTION, clip)  # it leads, at an unchanged speed
    slowing = clip.copy()
    slowing[-1, ROBOT, 3] = 5.0  # it braked during the clip: giving way, not claiming
    assert not audit.claim_shown(INTERSECTION, slowing)
    late = np.stack([_car(20.0, 55.0, 0.0, 4.0, 10), human[:11]], axis=1)  # 36 m at 4 m/s: 9 s
    assert not audit.claim_shown(INTERSECTION, late)


def test_conflict_is_whether_the_nominal_motions_meet():
    # The intersection robot's nominal speed is 8 m/s; the human keeps its start speed.
    meet = np.array([[30.0, 55.0, 0.0, 8.0], [65.0, 29.0, UP, 6.0]])
    assert audit.conflict(INTERSECTION, meet, 0.5)
    miss = np.array([[30.0, 55.0, 0.0, 8.0], [65.0, 2.0, UP, 1.0]])  # the human far back
    assert not audit.conflict(INTERSECTION, miss, 0.5)
    nominal = audit.nominal_states(INTERSECTION, meet)
    assert nominal[-1, ROBOT, 3] == pytest.approx(8.0, abs=0.05)
    assert nominal[-1, HUMAN, 3] == pytest.approx(6.0, abs=0.05)


def test_robot_difference_is_the_largest_gap_between_its_two_paths():
    a = np.zeros((5, 2, 4))
    b = np.zeros((5, 2, 4))
    b[2, ROBOT, :2] = [3.0, 4.0]
    b[3, HUMAN, :2] = [30.0, 40.0]  # the human's path does not count
    assert audit.robot_difference(a, b) == pytest.approx(5.0)


def _row(**changes) -> StartAudit:
    base = {
        "conflict": True,
        "robot_difference_m": 5.0,
        "clip_influence": True,
        "first": {"yield": "robot", "pass": "human"},
        "collision": {"yield": False, "pass": False},
        "points": {"yield": 20.0, "pass": 40.0},
        "min_distance_m": {"yield": 3.0, "pass": 1.0},
        "best_responder_choice": "yield",
    }
    return StartAudit(**{**base, **changes})


def test_summary_shares_and_points_are_counted_over_the_starts():
    rows = [
        _row(),
        _row(conflict=False, robot_difference_m=0.5, best_responder_choice="pass"),
        _row(first={"yield": "none", "pass": "robot"}, collision={"yield": False, "pass": True}),
        _row(clip_influence=False, points={"yield": 30.0, "pass": 30.0}),
    ]
    out = audit.summarise("highway", "stackelberg", rows)
    assert out["seeds"] == 4
    assert out["conflict_rate"] == 0.75
    assert out["robot_reacts"] == 0.75  # 0.5 m is not a reaction
    assert out["clip_influence"] == 0.75
    assert out["pass_human_first"] == 0.75
    assert out["yield_robot_first"] == 0.75
    assert out["collision_rate"] == 0.125  # one of eight outcomes
    diffs = [20.0, 20.0, 20.0, 0.0]
    assert out["points_pass_minus_yield"]["mean"] == pytest.approx(np.mean(diffs))
    assert out["points_pass_minus_yield"]["sd"] == pytest.approx(np.std(diffs, ddof=1), abs=0.01)
    assert out["best_responder_yields"] == 0.75
    assert out["rewards"] == HIGHWAY.default_rewards


# One seeded start per setting: the choice changes the robot's path and who went first.
@pytest.mark.parametrize("setting", ["highway", "intersection", "roundabout", "drone"])
def test_yield_and_pass_lead_to_different_robot_paths_and_the_right_first(setting):
    spec = TrialSpec(setting, "stackelberg", {}, 3, None)
    clip = run_clip(spec)
    yielded, passed = run_outcome(spec, clip, "yield"), run_outcome(spec, clip, "pass")
    assert audit.robot_difference(yielded.states, passed.states) > 1.0
    assert yielded.metrics["first"] == "robot"
    assert passed.metrics["first"] == "human"
    assert not yielded.metrics["collision"] and not passed.metrics["collision"]
    # The clip is the interaction's start in both (the choice comes after it).
    n = scenarios.get(setting).clip_steps + 1
    np.testing.assert_array_equal(yielded.states[:n], passed.states[:n])


def test_the_audit_command_prints_every_field_per_setting_and_planner():
    out = subprocess.run(
        [sys.executable, "-m", "server.cli", "audit", "--setting", "intersection", "--seeds", "3",
         "--processes", "1", "--json"],
        capture_output=True, text=True, check=True,
    )  # fmt: skip
    (row,) = json.loads(out.stdout)
    assert row["setting"] == "intersection" and row["planner"] == "stackelberg"
    assert row["seeds"] == 3
    for key in audit.AIMS:
        assert 0.0 <= row[key] <= 1.0, key
    assert set(row["points_pass_minus_yield"]) == {"mean", "sd"}
    bad = subprocess.run(
        [sys.executable, "-m", "server.cli", "audit", "--rewards", "nope", "--seeds", "1"],
        capture_output=True, text=True,
    )  # fmt: skip
    assert bad.returncode == 2 and "no reward set 'nope'" in bad.stderr
