"""How the simulated participant's car carries out yield and pass, on hand-built states."""

from __future__ import annotations

import math

import numpy as np
import pytest

from server.humans import scripted as maneuvers
from server.humans.scripted import ScriptedHuman
from server.sim import scenarios
from server.sim.agents import ROBOT

HIGHWAY = scenarios.get("highway")
INTERSECTION = scenarios.get("intersection")
UP = math.pi / 2


def test_a_yielding_driver_keeps_its_time_gap_behind_a_robot_in_its_lane():
    # Bumper gap 10 m (centres 18 m apart, cars 8 m long); the robot at 3 m/s, the human at 6.
    state = np.array([[55.0, 38.0, UP, 3.0], [55.0, 20.0, UP, 6.0]])
    want = 3.0 + maneuvers.FOLLOW_GAIN * (10.0 - (maneuvers.FOLLOW_MIN_GAP + 1.5 * 6.0))
    assert maneuvers._following_speed(HIGHWAY, state, 1.5) == pytest.approx(want)
    u = ScriptedHuman(HIGHWAY, "yield", state).control(state, 0.0)
    assert u[1] < 0  # it slows towards that speed
    beside = np.array([[65.0, 38.0, UP, 3.0], [55.0, 20.0, UP, 6.0]])  # the robot in its own lane
    assert maneuvers._following_speed(HIGHWAY, beside, 1.5) == np.inf


def test_a_passing_driver_takes_the_side_the_robot_is_moving_away_from():
    # The robot 1 m into the human's lane and steering further in: pass on the left.
    merging = np.array([[59.0, 40.0, UP + 0.4, 4.0], [55.0, 22.0, UP, 6.0]])
    route = ScriptedHuman(HIGHWAY, "pass", merging).route
    np.testing.assert_allclose(route[:, 0], 65.0)
    # The robot drifting back into its own lane: stay in yours and pass on the right.
    leaving = np.array([[59.0, 40.0, UP - 0.4, 4.0], [55.0, 22.0, UP, 6.0]])
    np.testing.assert_allclose(ScriptedHuman(HIGHWAY, "pass", leaving).route[:, 0], 55.0)


def test_the_last_moment_response_brakes_or_goes_on_whichever_avoids_contact():
    cruise = np.array([0.0, 1.0])
    # The robot parked across the human's lane 1 m ahead of its bumper: brake.
    ahead = np.array([[65.0, 36.0, 0.0, 0.0], [65.0, 29.0, UP, 6.0]])
    np.testing.assert_allclose(maneuvers._emergency(INTERSECTION, ahead, cruise), [0.0, -4.0])
    # Nearly across, the robot coming from the side: stopping is what gets hit, going on clears.
    crossing = np.array([[57.25, 55.0, 0.0, 6.0], [65.0, 60.75, UP, 6.0]])
    u = maneuvers._emergency(INTERSECTION, crossing, cruise)
    assert u[1] == INTERSECTION.human.max_accel
    # Nothing near: the manoeuvre's own control.
    far = np.array([[20.0, 55.0, 0.0, 4.0], [65.0, 10.0, UP, 6.0]])
    np.testing.assert_array_equal(maneuvers._emergency(INTERSECTION, far, cruise), cruise)


def test_at_the_intersection_a_yielding_driver_waits_until_the_robot_has_crossed():
    waiting = np.array([[62.0, 55.0, 0.0, 8.0], [65.0, 38.0, UP, 0.0]])  # the robot mid-crossing
    human = ScriptedHuman(INTERSECTION, "yield", waiting)
    assert not human.robot_has_cleared(waiting[ROBOT])
    assert human.control(waiting, 1.0)[1] <= 0.0  # it stays put
    cleared = np.array([[80.0, 55.0, 0.0, 8.0], [65.0, 38.0, UP, 0.0]])  # its rear past x = 70
    assert human.robot_has_cleared(cleared[ROBOT])
    assert human.control(cleared, 1.5)[1] > 0.0  # then it goes


def test_a_choice_a_setting_has_no_manoeuvre_for_is_refused():
    with pytest.raises(ValueError, match="no manoeuvre for 'wave'"):
        maneuvers.maneuver(HIGHWAY, "wave")
