"""The compiled kernels give the numpy reference's numbers bit for bit, in every scenario,
at their call sites and on states no trial would reach (far off the route, at the speed
limits, controls beyond the bounds)."""

from __future__ import annotations

import dataclasses
import multiprocessing
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

import server
from server import BLAS_CORE, NUMPY_FEATURES_OFF
from server.humans import scripted
from server.planners.candidates import ManeuverTables, generate_sets
from server.sim import controllers, dynamics, geometry, kernels, scenarios, tracking, world
from server.sim.agents import HUMAN, ROBOT
from server.sim.rollout import score_pairs
from server.study.config import ConditionConfig
from server.study.trial import CHOICES, TrialSpec, run_trials

SETTINGS = scenarios.names()  # the drone's point masses as well as the cars


def _states(sc, rng: np.random.Generator, n: int, spread: float = 6.0) -> np.ndarray:  # type: ignore[no-untyped-def]
    """``n`` joint states ``(n, 2, 4)`` around the scenario's starts, pushed off them."""
    starts = np.stack([sc.sample_initial(rng) for _ in range(n)])
    starts[..., :2] += rng.normal(scale=spread, size=(n, 2, 2))
    if sc.robot.kind == "car":
        starts[..., 2] += rng.normal(scale=0.6, size=(n, 2))
        starts[..., 3] = rng.uniform(-1.0, sc.robot.max_speed + 2.0, size=(n, 2))
    else:
        starts[..., 2:] += rng.normal(scale=1.5, size=(n, 2, 2))
    return starts


def _both(fn):  # type: ignore[no-untyped-def]
    """``fn()`` compiled and as the numpy reference."""
    assert kernels.compiled()
    fast = fn()
    with kernels.numpy_reference():
        assert not kernels.compiled()
        slow = fn()
    return fast, slow


def _equal(a, b) -> None:  # type: ignore[no-untyped-def]
    if isinstance(a, (tuple, list)):
        assert len(a) == len(b)
        for x, y in zip(a, b, strict=True):
            _equal(x, y)
        return
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape and a.dtype == b.dtype
    assert np.array_equal(a, b, equal_nan=True), np.abs(a - b).max()


@pytest.mark.parametrize("setting", SETTINGS)
def test_planner_candidates_are_the_reference_bit_for_bit(setting):
    sc = scenarios.get(setting)
    model = dataclasses.replace(sc, dt=0.3)  # the planners' model of the world
    tables = ManeuverTables.of(model)
    states = _states(sc, np.random.default_rng(1), 8)
    fast, slow = _both(lambda: generate_sets(model, tables, states, 10, (2, 0, 4)))
    (robot_f, humans_f), (robot_s, humans_s) = fast, slow
    _equal((robot_f.controls, robot_f.states), (robot_s.controls, robot_s.states))
    for h_f, h_s in zip(humans_f, humans_s, strict=True):
        _equal((h_f.controls, h_f.states), (h_s.controls, h_s.states))


@pytest.mark.parametrize("setting", SETTINGS)
def test_route_tracking_without_per_manoeuvre_speed_bounds_is_the_reference(setting):
    sc = scenarios.get(setting)
    table = ManeuverTables.of(sc).human
    k = len(table.route_idx)
    start = _states(sc, np.random.default_rng(2), k)[:, HUMAN]
    speeds = np.random.default_rng(3).uniform(0.0, sc.human.max_speed, size=(k, 12))

    def run():  # type: ignore[no-untyped-def]
        return tracking.track(sc.human, start, table.routes, table.route_idx, speeds, 12, 0.1)

    _equal(*_both(run))


@pytest.mark.parametrize("setting", SETTINGS)
def test_rollouts_and_steps_are_the_reference_even_beyond_the_control_bounds(setting):
    sc = scenarios.get(setting)
    rng = np.random.default_rng(4)
    start = _states(sc, rng, 6)[:, ROBOT]
    controls = rng.normal(scale=3.0, size=(6, 5, 10, 2))  # steering and accel far past bounds
    _equal(*_both(lambda: dynamics.rollout(start[:, None], controls, 0.3, sc.robot)))
    one = controls[:, 0, 0]
    _equal(*_both(lambda: dynamics.step(start, one, sc.dt, sc.robot)))
    both = _states(sc, rng, 6)
    u = rng.normal(scale=3.0, size=(6, 2, 2))
    _equal(*_both(lambda: world.step_worlds(sc, both, u)))


@pytest.mark.parametrize("setting", SETTINGS)
def test_route_following_and_projection_are_the_reference(setting):
    sc = scenarios.get(setting)
    states = _states(sc, np.random.default_rng(5), 16, spread=15.0)[:, HUMAN]
    route = sc.route("human")
    speeds = np.linspace(0.0, sc.human.max_speed, 16)
    _equal(*_both(lambda: controllers.follow_route(states, route, speeds, sc.human)))
    _equal(*_both(lambda: controllers.project(states[:, :2], route)))
    # Past either end of the route: the projection clamps, the look-ahead holds the end.
    ends = np.stack([route[0] - 20.0, route[-1] + 20.0])
    _equal(*_both(lambda: controllers.project(ends, route)))


@pytest.mark.parametrize("setting", SETTINGS)
def test_pair_scores_with_and_without_reach_are_the_reference(setting):
    sc = scenarios.get(setting)
    rng = np.random.default_rng(6)
    start = _states(sc, rng, 3, spread=2.0)
    robot = dynamics.rollout(start[:, None, ROBOT], rng.normal(size=(3, 7, 10, 2)), 0.3, sc.robot)
    human = dynamics.rollout(start[:, None, HUMAN], rng.normal(size=(3, 5, 10, 2)), 0.3, sc.human)
    costs = sc.reward_set("authors") if "authors" in sc.reward_sets else None
    for reach in (None, 0.5, 2.0):
        fast, slow = _both(lambda r=reach: score_pairs(sc, robot, human, 0.5, costs, reach=r))
        for field in ("collision", "robot_reward", "human_reward", "separation", "robot_task"):
            a, b = getattr(fast, field), getattr(slow, field)
            assert (a is None) == (b is None), field
            if a is not None:
                _equal(a, b)


@pytest.mark.parametrize("setting", SETTINGS)
def test_the_scripted_humans_emergency_responses_are_the_reference(setting):
    sc = scenarios.get(setting)
    rng = np.random.default_rng(7)
    # Close enough to touch within the emergency horizon in many of them.
    states = _states(sc, rng, 300, spread=0.0)
    states[:, HUMAN, :2] = states[:, ROBOT, :2] + rng.normal(scale=4.0, size=(300, 2))
    u = rng.normal(size=(300, 2))
    fast, slow = _both(lambda: scripted._emergencies(sc, states, u))
    reference = np.stack([scripted._emergency(sc, s, u[b]) for b, s in enumerate(states)])
    _equal(fast, reference)
    _equal(slow, reference)
    assert not np.array_equal(fast, u)  # some of them did respond


@pytest.mark.parametrize("setting", SETTINGS)
def test_on_road_is_the_reference_on_and_off_the_road(setting):
    sc = scenarios.get(setting)
    points = np.random.default_rng(8).uniform(-60.0, 60.0, size=(4, 500, 2))
    fast, slow = _both(lambda: geometry.inside_any(points, sc.drivable))
    _equal(fast, slow)
    assert fast.any() and not fast.all()


@pytest.mark.parametrize("planner", ["stackelberg", "noise", "state-entropy", "belief-entropy"])
def test_whole_trials_of_every_planner_are_the_reference(planner):
    params = dict(ConditionConfig(name="c", planner=planner).params)
    specs = [TrialSpec(s, planner, params, 11, None) for s in ("highway", "intersection",
                                                               "roundabout")]  # fmt: skip
    fast, slow = _both(lambda: run_trials(specs))
    for (clip_f, out_f), (clip_s, out_s) in zip(fast, slow, strict=True):
        _equal((clip_f.states, clip_f.controls), (clip_s.states, clip_s.controls))
        assert clip_f.memory == clip_s.memory
        for choice in CHOICES:
            _equal(out_f[choice].states, out_s[choice].states)
            assert out_f[choice].robot_memory_after == out_s[choice].robot_memory_after


def test_warming_compiles_every_kernel():
    kernels.warm()
    # The entry points (the helpers they call are compiled into them).
    dispatchers = {
        n: f for n, f in vars(kernels).items() if hasattr(f, "signatures") and n[0] != "_"
    }
    assert {
        "track_cars",
        "bicycle_rollouts",
        "point_mass_rollouts",
        "car_pairs",
        "shaped_pairs",
    } <= set(dispatchers)
    assert [n for n, f in dispatchers.items() if not f.signatures] == []


def _avx512_targets_on() -> list[str]:
    """The AVX-512 targets this process's numpy dispatches to and has switched on."""
    try:
        from numpy._core import _multiarray_umath as umath
    except ImportError:  # numpy 1.26
        from numpy.core import _multiarray_umath as umath
    off = set(NUMPY_FEATURES_OFF.split())
    return [t for t in umath.__cpu_dispatch__ if t in off and umath.__cpu_features__.get(t)]


def _blas_cores() -> list[str]:
    """The kernels each OpenBLAS loaded in this process runs (numpy's and scipy's)."""
    import scipy.linalg  # noqa: F401  (loads scipy's OpenBLAS beside numpy's)
    import threadpoolctl

    return [i["architecture"] for i in threadpoolctl.threadpool_info() if "architecture" in i]


def test_numpy_and_openblas_run_no_avx512_kernels_here_nor_in_a_spawned_process():
    # Where the processor has AVX-512, numpy's own kernels there differ in the last bit
    # from the kernels' C library: every test above failed on such a machine unpinned.
    assert _avx512_targets_on() == []
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(1, mp_context=ctx) as pool:
        assert pool.submit(_avx512_targets_on).result() == []
        if server._has_avx2():  # OpenBLAS's choice is pinned only where Haswell's run
            assert set(_blas_cores()) == set(pool.submit(_blas_cores).result()) == {BLAS_CORE}
