"""Exact contact tests against shapely's independent polygon clipping."""

import numpy as np
import pytest
import shapely
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from server.sim import geometry
from server.sim.geometry import Shape


def _polygons(center, heading, length, width):
    return shapely.polygons(geometry.box_corners(center, heading, length, width))


def _overlap_area(pa, pb):
    # Snap rounding (grid_size) keeps GEOS's overlay robust for nearly coincident
    # edges, where the floating overlay can return a degenerate, zero-area result.
    return shapely.area(shapely.intersection(pa, pb, grid_size=1e-9))


def test_overlap_matches_polygon_clipping_on_many_random_pairs():
    rng = np.random.default_rng(11)
    n = 20_000
    ca, cb = rng.uniform(0, 20, (n, 2)), rng.uniform(0, 20, (n, 2))
    ha, hb = rng.uniform(-np.pi, np.pi, n), rng.uniform(-np.pi, np.pi, n)
    la, wa, lb, wb = 8.0, 4.0, 6.0, 2.5
    ours = geometry.boxes_overlap(ca, ha, la, wa, cb, hb, lb, wb)
    area = _overlap_area(_polygons(ca, ha, la, wa), _polygons(cb, hb, lb, wb))
    gap = shapely.distance(_polygons(ca, ha, la, wa), _polygons(cb, hb, lb, wb))
    clear = (area > 1e-7) | (gap > 1e-7)  # leave out grazing contacts too close to call
    assert clear.mean() > 0.999
    np.testing.assert_array_equal(ours[clear], area[clear] > 0)
    assert 0.1 < ours.mean() < 0.9  # both outcomes are well represented


box = st.tuples(
    st.floats(-30, 30), st.floats(-30, 30), st.floats(-7, 7), st.floats(0.5, 10), st.floats(0.5, 10)
)


@settings(max_examples=2000, deadline=None)
@given(a=box, b=box)
def test_overlap_and_distance_match_shapely(a, b):
    (xa, ya, ha, la, wa), (xb, yb, hb, lb, wb) = a, b
    pa = _polygons(np.array([xa, ya]), np.array(ha), la, wa)
    pb = _polygons(np.array([xb, yb]), np.array(hb), lb, wb)
    area = _overlap_area(pa, pb)
    gap = shapely.distance(pa, pb)
    assume(area > 1e-7 or gap > 1e-7)  # leave out contacts too close to call in floating point
    args = (np.array([xa, ya]), np.array(ha), la, wa, np.array([xb, yb]), np.array(hb), lb, wb)
    ours = geometry.boxes_overlap(*args)
    assert bool(ours) == (area > 0)
    # Growing both boxes by g on every side overlaps exactly when the separation is below g.
    sep = float(geometry.box_separation(*args))
    for g in (0.3, 1.0):
        grown = (args[0], args[1], la + 2 * g, wa + 2 * g, args[4], args[5], lb + 2 * g, wb + 2 * g)
        if abs(sep - g) > 1e-9:
            assert bool(geometry.boxes_overlap(*grown)) == (sep < g)
    np.testing.assert_allclose(geometry.box_distance(*args), shapely.distance(pa, pb), atol=1e-9)


def test_touching_boxes_do_not_overlap_and_have_zero_gap():
    c0, c1 = np.array([0.0, 0.0]), np.array([8.0, 0.0])
    assert not geometry.boxes_overlap(c0, 0.0, 8, 4, c1, 0.0, 8, 4)
    assert geometry.box_distance(c0, 0.0, 8, 4, c1, 0.0, 8, 4) == 0.0
    assert geometry.boxes_overlap(c0, 0.0, 8, 4, c1 - [1e-9, 0], 0.0, 8, 4)
    np.testing.assert_allclose(geometry.box_distance(c0, 0.0, 8, 4, c1 + [3, 0], 0.0, 8, 4), 3.0)


def test_discs():
    assert geometry.disc_distance(np.array([0.0, 0]), 1.0, np.array([1.5, 0]), 1.0) < 0
    assert geometry.disc_distance(np.array([0.0, 0]), 1.0, np.array([2.0, 0]), 1.0) == 0
    np.testing.assert_allclose(
        geometry.disc_distance(np.array([0.0, 0]), 1, np.array([3.0, 4]), 1), 3
    )


def test_shapes_contain_their_points_and_reject_bad_parameters():
    rect, ring = Shape("rect", (0, 0, 10, 5)), Shape("annulus", (0, 0, 2, 4))
    pts = np.array([[5, 2.5], [10, 5], [11, 1], [3, 0], [1, 0], [0, 4.0001], [-3, -1]])
    np.testing.assert_array_equal(rect.contains(pts), [1, 1, 0, 1, 1, 1, 0])
    np.testing.assert_array_equal(ring.contains(pts), [0, 0, 0, 1, 0, 0, 1])
    np.testing.assert_array_equal(geometry.inside_any(pts, (rect, ring)), [1, 1, 0, 1, 1, 1, 1])
    for kind, params in [("rect", (0, 0, 0, 1)), ("annulus", (0, 0, 3, 2)), ("disc", (0, 0, 1, 2))]:
        try:
            Shape(kind, params)
        except ValueError as exc:
            assert str(exc)
        else:
            raise AssertionError(f"{kind} {params} was accepted")


def test_separation_within_reach_is_exact_for_every_radius_it_covers():
    from server.sim import scenarios, world

    sc = scenarios.get("highway")
    rng = np.random.default_rng(7)
    # Robot and human states (K, 1, T, 4) x (1, M, T, 4): pairs from touching to far apart.
    robot = rng.uniform([50, 0, 0, 0], [60, 60, 2 * np.pi, 8], (30, 1, 8, 4))
    human = rng.uniform([50, 0, 0, 0], [60, 60, 2 * np.pi, 8], (1, 40, 8, 4))
    reach = 0.5
    exact = world.separation(sc, robot, human)
    within = world.separation(sc, robot, human, reach=reach)
    assert within.shape == exact.shape == (30, 40, 8)
    near = exact < reach
    assert 0.01 < near.mean() < 0.5  # the sample holds both kinds of pair
    np.testing.assert_array_equal(within[near], exact[near])
    # Beyond reach a lower bound that never falls below reach: no test sep < g, g <= reach, flips.
    assert (within[~near] >= reach).all() and (within[~near] <= exact[~near]).all()
    for g in (0.0, 0.25, reach):
        np.testing.assert_array_equal(within < g, exact < g)
    np.testing.assert_array_equal(world.collide(sc, robot, human, inflate=reach), exact < reach)


@pytest.mark.parametrize("human_shape", [(4,), (1, 4)])
def test_separation_within_reach_takes_one_human_state_against_many_robot_states(human_shape):
    # A one-step horizon plans many robot states against the human's one state; this
    # raised an IndexError (a `noise` robot with horizon 1 crashed its outcome).
    from server.sim import scenarios, world

    sc = scenarios.get("highway")
    rng = np.random.default_rng(3)
    robot = rng.uniform([35, -10, 0, 0], [75, 20, 2 * np.pi, 8], (25, 4))
    human = np.array([55.0, 5.0, 0.0, 4.0]).reshape(human_shape)
    exact = world.separation(sc, robot, np.broadcast_to(human.reshape(4), (25, 4)))
    within = world.separation(sc, robot, human, reach=1.0)
    assert within.shape == (25,)
    near = exact < 1.0
    assert near.any() and (~near).any()
    np.testing.assert_array_equal(within[near], exact[near])
