"""Simulated trials shared across hosts in Redis: read back exactly, never as code, and a
store that cannot be reached costs a simulation, not an error."""

from __future__ import annotations

import pickle
import subprocess
import sys
import uuid
from collections.abc import Iterator

import numpy as np
import pytest

from server.study.config import ConditionConfig
from server.study.precompute import TrialCache, simulate_trials
from server.study.trial import TrialSpec
from server.study.trial_store import RedisTrials, decode, encode


def _spec(seed: int) -> TrialSpec:
    params = dict(ConditionConfig(name="c", planner="belief-entropy").params)
    return TrialSpec("roundabout", "belief-entropy", params, seed, None)


def _same(a, b) -> None:  # type: ignore[no-untyped-def]
    (clip_a, out_a), (clip_b, out_b) = a, b
    for field in ("start", "states", "controls", "robot_action"):
        assert np.array_equal(getattr(clip_a, field), getattr(clip_b, field))
    assert clip_a.memory == clip_b.memory
    assert list(out_a) == list(out_b)
    for choice in out_a:
        assert np.array_equal(out_a[choice].states, out_b[choice].states)
        assert np.array_equal(out_a[choice].controls, out_b[choice].controls)
        assert vars(out_a[choice]).keys() == vars(out_b[choice]).keys()
        for key in ("metrics", "points", "robot_memory_before", "robot_memory_after", "choice"):
            assert getattr(out_a[choice], key) == getattr(out_b[choice], key)


@pytest.fixture
def store(redis_url: str) -> Iterator[RedisTrials]:
    prefix = f"influence-test:{uuid.uuid4().hex}:"
    trials = RedisTrials(redis_url, ttl_s=600, prefix=prefix)
    yield trials
    for key in trials._redis.scan_iter(match=prefix + "*"):
        trials._redis.delete(key)
    trials.close()


def test_a_trial_encoded_for_the_store_decodes_to_the_same_numbers_and_junk_is_refused():
    [trial] = simulate_trials([_spec(1)])
    _same(decode(encode(trial)), trial)
    with pytest.raises(ValueError, match="not a stored trial"):
        decode(b"not even compressed")
    with pytest.raises(ValueError, match="not a stored trial"):
        decode(pickle.dumps(trial))


def test_a_second_hosts_cache_reads_the_trial_the_first_host_simulated(store):
    first, second = TrialCache(workers=1, store=store), TrialCache(workers=1, store=store)
    made = first.trial(_spec(2)).result(timeout=300)
    got = second.trial(_spec(2))
    assert got.done() and second.batches == [] and second.pending == 0  # read, not run
    _same(got.result(), made)
    assert store._redis.ttl(store.prefix + TrialCache.key(_spec(2))) > 0  # it expires
    first.shutdown()
    second.shutdown()


def test_a_value_at_a_trials_key_that_is_not_a_stored_trial_is_simulated_not_loaded(store):
    spec = _spec(3)
    store._redis.set(store.prefix + TrialCache.key(spec), pickle.dumps("not ours"))
    cache = TrialCache(workers=1, store=store)
    got = cache.trial(spec).result(timeout=300)
    assert cache.batches == [("roundabout", "belief-entropy", 1)]
    _same(got, simulate_trials([spec])[0])
    _same(store.get(TrialCache.key(spec)), got)  # and the real trial replaced it
    cache.shutdown()


def test_a_store_nobody_answers_is_a_miss_and_serve_refuses_to_start_with_it():
    unreachable = "redis://127.0.0.1:1/0"
    gone = RedisTrials(unreachable)
    assert "cannot reach the trial store" in (gone.reachable() or "")
    cache = TrialCache(workers=1, store=gone)
    _same(cache.trial(_spec(4)).result(timeout=300), simulate_trials([_spec(4)])[0])
    cache.shutdown()
    run = subprocess.run(
        [sys.executable, "-m", "server.cli", "serve", "--db", "sqlite:///:memory:",
         "--trial-store", unreachable],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert run.returncode == 2
    assert "error: cannot reach the trial store at redis://127.0.0.1:1/0" in run.stderr
