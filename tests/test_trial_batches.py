"""The trial cache's lockstep batches: trials that queue while the simulation slots are
busy share their planning, the most urgent first, each exactly the trial alone."""

from __future__ import annotations

import multiprocessing
import threading
import time
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

import numpy as np
import pytest

from server.study.config import ConditionConfig
from server.study.precompute import (
    LONE_TRIAL_S,
    MAX_BATCH,
    MAX_PENDING,
    TrialCache,
    queue_wait,
    simulate_shared_trials,
    simulate_trial,
)
from server.study.trial import TrialSpec


def _spec(seed: int, planner: str = "stackelberg", setting: str = "intersection") -> TrialSpec:
    params = dict(ConditionConfig(name="c", planner=planner).params)
    return TrialSpec(setting, planner, params, seed, None)


def _same(a, b) -> None:  # type: ignore[no-untyped-def]
    (clip_a, out_a), (clip_b, out_b) = a, b
    assert np.array_equal(clip_a.states, clip_b.states)
    assert list(out_a) == list(out_b)
    for choice in out_a:
        assert np.array_equal(out_a[choice].states, out_b[choice].states)
        assert out_a[choice].robot_memory_after == out_b[choice].robot_memory_after


def _blocked_pool() -> tuple[ThreadPoolExecutor, threading.Event]:
    """A one-thread pool that runs nothing until the event is set."""
    release = threading.Event()
    pool = ThreadPoolExecutor(1)
    pool.submit(release.wait)
    return pool, release


def test_trials_queued_while_the_slot_is_busy_run_as_one_batch_per_planner_urgent_first():
    pool, release = _blocked_pool()
    cache = TrialCache(workers=1, pool=pool)
    first = cache.trial(_spec(0))  # takes the one slot (behind the blocker)
    asked = [cache.trial(_spec(s)) for s in (1, 2)]
    warmed = _spec(9, planner="noise")
    cache.warm(warmed)  # behind the urgent ones
    last = cache.trial(_spec(3))
    assert cache.pending == 5 and cache.batches == [("intersection", "stackelberg", 1)]
    release.set()
    results = [f.result(timeout=300) for f in (first, *asked, last)]
    cache.trial(warmed).result(timeout=300)
    # The slot came free to three alike trials queued together, then the warmed one.
    assert cache.batches == [
        ("intersection", "stackelberg", 1),
        ("intersection", "stackelberg", 3),
        ("intersection", "noise", 1),
    ]
    assert cache.pending == 0
    for seed, got in zip((0, 1, 2, 3), results, strict=True):
        _same(got, simulate_trial(_spec(seed)))
    cache.shutdown()


def test_a_warmed_trial_a_participant_then_asks_for_jumps_the_queue():
    pool, release = _blocked_pool()
    cache = TrialCache(workers=1, pool=pool)
    cache.trial(_spec(0))  # the slot
    cache.warm(_spec(1, setting="highway"))
    cache.warm(_spec(2, setting="roundabout"))
    needed = cache.trial(_spec(2, setting="roundabout"))  # asked for: to the front
    release.set()
    needed.result(timeout=300)
    cache.trial(_spec(1, setting="highway")).result(timeout=300)
    # The roundabout trial's batch started before the highway one's, warmed earlier.
    assert [(setting, n) for setting, _, n in cache.batches] == [
        ("intersection", 1), ("roundabout", 1), ("highway", 1),
    ]  # fmt: skip
    assert cache.known == 3
    cache.shutdown()


def _busy(started: str) -> None:
    """A simulation that outlasts any wait (runs in the pool's process)."""
    Path(started).touch()
    time.sleep(600)


def test_a_stopping_cache_ends_its_processes_running_simulation_instead_of_awaiting_it(
    tmp_path,
):
    pool = ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn"))
    started = tmp_path / "started"
    running = pool.submit(_busy, str(started))
    cache = TrialCache(workers=1, pool=pool)
    waiting = cache.trial(_spec(0))  # behind the running one
    queued = cache.trial(_spec(1, planner="noise"))  # no slot: in the cache's queue
    deadline = time.monotonic() + 300
    while not started.exists():
        assert time.monotonic() < deadline, "the pool's process never started"
        time.sleep(0.05)
    cache.shutdown()  # awaited, the running simulation would hold it for 600 s
    assert isinstance(running.exception(timeout=60), BrokenProcessPool)
    for fut in (waiting, queued):
        with pytest.raises(RuntimeError):
            fut.result(timeout=60)


def test_a_full_queue_asks_for_the_wait_of_a_lockstep_batch_not_of_its_trials_one_by_one():
    assert MAX_PENDING <= MAX_BATCH  # a full queue is one batch a slot
    alone = MAX_PENDING * LONE_TRIAL_S  # the queue simulated one trial after another
    assert 1 <= queue_wait(MAX_PENDING, 1) < alone
    waits = [queue_wait(n, 1) for n in range(0, 4 * MAX_PENDING, 7)]
    assert waits == sorted(waits) and waits[0] == 1  # longer with the queue, at least 1 s
    assert queue_wait(MAX_PENDING, 2) <= queue_wait(MAX_PENDING, 1)  # shorter with slots
    assert queue_wait(10**6, 1) == 30  # capped


def test_the_one_by_one_path_of_before_batches_gives_the_same_trials():
    batched, before = TrialCache(workers=1), TrialCache(workers=1, batch=0)
    for seed in (4, 5):
        _same(batched.trial(_spec(seed)).result(), before.trial(_spec(seed)).result())
    batched.shutdown()
    before.shutdown()


def test_two_processes_batches_that_overlap_simulate_each_shared_trial_once(tmp_path):
    specs = [_spec(s) for s in (6, 7, 8)]
    with ThreadPoolExecutor(2) as pool:
        a, b = pool.map(
            lambda batch: simulate_shared_trials(batch, str(tmp_path)),
            [specs[:2], specs[1:]],
        )
    files = sorted(tmp_path.glob("*.trial"))
    assert len(files) == 3
    _same(a[1], b[0])  # the trial both asked for
    for spec, got in zip(specs, [a[0], a[1], b[1]], strict=True):
        _same(got, simulate_trial(spec))
    written = [f.stat().st_mtime_ns for f in files]
    again = simulate_shared_trials(specs, str(tmp_path))  # all three read, none simulated
    assert [f.stat().st_mtime_ns for f in sorted(tmp_path.glob("*.trial"))] == written
    _same(again[2], b[1])
