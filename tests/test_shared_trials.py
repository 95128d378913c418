"""Simulated trials shared by a server's worker processes through a directory, waited for
without a thread, and the pool of connections that fits the server's threads."""

from __future__ import annotations

import asyncio
import os
import subprocess
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from sqlalchemy import text

from bench.served import STARTUP_S
from server.api.threads import GENERAL, TRIALS
from server.bots import free_port, run_bots, spawn_server, wait_until_up
from server.store.db import (
    POOL_SIZE,
    Checkpointer,
    make_engine,
    migrate,
    reader_factory,
    session_factory,
    transaction,
)
from server.study.config import StudyConfig
from server.study.precompute import TrialCache, shared_directory, simulate_shared, sweep
from server.study.trial import TrialSpec
from tests.studies import create_open_study


def _spec(seed: int = 3) -> TrialSpec:
    cond = StudyConfig(name="s").conditions[0]
    return TrialSpec("highway", cond.planner, dict(cond.params), seed, None)


def _same(a, b) -> None:  # type: ignore[no-untyped-def]
    (clip_a, out_a), (clip_b, out_b) = a, b
    assert np.array_equal(clip_a.states, clip_b.states)
    for choice in out_a:
        assert np.array_equal(out_a[choice].states, out_b[choice].states)
        assert out_a[choice].points == out_b[choice].points


def test_a_second_worker_reads_the_trial_the_first_simulated_instead_of_simulating_it(tmp_path):
    first = TrialCache(workers=1, shared=str(tmp_path))
    second = TrialCache(workers=1, shared=str(tmp_path))
    spec = _spec()
    made = first.trial(spec).result()
    [file] = list(tmp_path.glob("*.trial"))
    written = file.stat().st_mtime_ns
    read = second.trial(spec)
    # Read at once by the asking thread, not queued behind the pool's simulations.
    assert read.done() and second.pending == 0
    _same(read.result(), made)
    assert file.stat().st_mtime_ns == written  # read, not simulated and written again
    first.shutdown()
    second.shutdown()


def test_a_worker_with_the_trial_still_queued_reads_the_one_another_worker_finished(tmp_path):
    # The second worker warmed the trial (after the participant's previous choice), but
    # its pool is busy; the first worker served the clip from its own simulation. The
    # choice, on the second worker, must not wait for the queue.
    busy = threading.Event()
    blocked = ThreadPoolExecutor(1)
    blocked.submit(busy.wait)
    first = TrialCache(workers=1, shared=str(tmp_path))
    second = TrialCache(workers=1, shared=str(tmp_path), pool=blocked)
    spec = _spec(seed=11)
    second.warm(spec)
    assert second.pending == 1 and not second.trial(spec).done()  # queued, no file yet
    made = first.trial(spec).result()
    read = second.trial(spec)
    assert read.done()
    _same(read.result(), made)
    busy.set()
    first.shutdown()
    second.shutdown()


def test_two_processes_asking_at_once_get_one_simulation_written_once(tmp_path):
    spec = _spec(seed=4)
    with ThreadPoolExecutor(2) as pool:  # two open lock files: flock tells them apart
        a, b = pool.map(lambda _: simulate_shared(spec, str(tmp_path)), range(2))
    _same(a, b)
    assert len(list(tmp_path.glob("*.trial"))) == 1
    assert not list(tmp_path.glob("*.part"))  # written under another name, then renamed


def test_sweep_deletes_only_files_older_than_the_limit(tmp_path):
    simulate_shared(_spec(seed=5), str(tmp_path))
    assert sweep(tmp_path, before=0.0) == 0
    assert sweep(tmp_path, before=time.time() + 1) == 2  # the trial and its lock file
    assert list(tmp_path.iterdir()) == []


def test_the_shared_directory_is_private_and_removed_unless_it_was_given(tmp_path):
    with shared_directory() as made:
        assert os.stat(made).st_mode & 0o077 == 0
    assert not os.path.exists(made)
    given = tmp_path / "trials"
    with shared_directory(str(given)) as kept:
        assert kept == str(given)
    assert given.is_dir()


def test_a_request_that_goes_away_leaves_its_simulation_running_for_the_retry():
    cache = TrialCache(workers=1)
    busy, wanted = _spec(seed=6), _spec(seed=7)
    cache.warm(busy)  # the one pool thread is taken: the wanted trial waits in the queue

    async def leave() -> None:
        waiting = asyncio.ensure_future(cache.simulated(wanted))
        await asyncio.sleep(0)
        waiting.cancel()
        try:
            await waiting
        except asyncio.CancelledError:
            pass

    # In a thread of its own: Playwright's sync API keeps an event loop running in the
    # main thread once a browser test has run.
    runner = threading.Thread(target=asyncio.run, args=(leave(),))
    runner.start()
    runner.join()
    fut = cache.trial(wanted)
    assert not fut.cancelled()
    _, outcomes = fut.result()
    assert set(outcomes) == {"yield", "pass"}
    cache.shutdown()


def test_every_thread_of_the_server_can_hold_a_connection_at_once():
    assert GENERAL + TRIALS <= POOL_SIZE


def test_a_participant_lookup_on_postgresql_leaves_no_transaction_open(pg_url):
    engine = make_engine(pg_url)
    for per_statement, open_after in ((True, False), (False, True)):
        with reader_factory(engine, per_statement=per_statement)() as s:
            s.execute(text("SELECT 1"))
            raw = s.connection().connection.dbapi_connection
            assert (raw.info.transaction_status.name == "INTRANS") is open_after
    engine.dispose()


def test_two_workers_of_one_server_leave_every_trial_in_its_trial_dir(pg_url, tmp_path):
    engine = make_engine(pg_url)
    migrate(pg_url)
    with transaction(session_factory(engine)) as s:
        create_open_study(s, StudyConfig(name="shared", trials_per_setting=1))
    engine.dispose()
    port = free_port()
    shared = tmp_path / "trials"
    server = spawn_server(pg_url, port, workers=2, env={"INFLUENCE_TRIAL_DIR": str(shared)})
    try:
        url = f"http://127.0.0.1:{port}"
        wait_until_up(url, timeout=STARTUP_S)
        result = run_bots(url, "shared", n=4, concurrency=4)
        assert (result["errors"], result["completed"], result["trials"]) == (0, 4, 12)
        # Every trial a participant met is there for either worker, once (by its key).
        assert len(list(shared.glob("*.trial"))) == 12
    finally:
        server.terminate()
        server.wait(timeout=60)


def test_the_servers_sqlite_commits_leave_the_checkpoints_to_its_thread(tmp_path):
    url = f"sqlite:///{tmp_path / 'c.db'}"
    migrate(url)
    engine = make_engine(url, checkpoint_apart=True)
    with engine.connect() as conn:
        assert conn.exec_driver_sql("PRAGMA wal_autocheckpoint").scalar() == 0
    for i in range(50):
        with transaction(session_factory(engine)) as s:
            create_open_study(s, StudyConfig(name=f"s{i}"))
    busy, in_wal, copied = Checkpointer(engine).checkpoint()
    assert busy == 0 and in_wal > 0 and copied == in_wal  # what the commits left, copied
    engine.dispose()


def test_a_server_stopped_by_sigterm_leaves_no_simulation_process_behind(tmp_path):
    url = f"sqlite:///{tmp_path / 'stop.db'}"
    migrate(url)  # a three-trial study: the pool needs to have run, not a whole demo
    engine = make_engine(url)
    with transaction(session_factory(engine)) as s:
        create_open_study(s, StudyConfig(name="stop", trials_per_setting=1))
    engine.dispose()
    port = free_port()
    server = spawn_server(url, port)
    try:
        wait_until_up(f"http://127.0.0.1:{port}", timeout=STARTUP_S)
        result = run_bots(f"http://127.0.0.1:{port}", "stop", n=1, concurrency=1)
        assert result["errors"] == 0 and result["trials"] > 0  # the pool has run
        # The simulation processes (not multiprocessing's resource tracker, which ends
        # on its own once every process that holds its pipe has).
        found = subprocess.run(
            ["pgrep", "-P", str(server.pid), "-f", "spawn_main"],
            capture_output=True, text=True, check=True,
        ).stdout.split()  # fmt: skip
        assert found  # spawned as the trials needed them
    finally:
        server.terminate()
        server.wait(timeout=60)
    assert [pid for pid in found if os.path.exists(f"/proc/{pid}")] == []
