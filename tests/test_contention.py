"""What keeps a participant's request from waiting behind others in one server process:
SQLite writers queue in the process instead of in SQLite's sleeping busy handler, and
the simulation processes take only the cycles nothing else wants."""

from __future__ import annotations

import multiprocessing
import os
import subprocess
import sys
import threading
from concurrent.futures import ProcessPoolExecutor

import pytest
from sqlalchemy import event, text

from server.store.db import make_engine
from server.study.precompute import _start_pool_process

WRITERS, EACH = 8, 25


def _engine_that_never_waits_in_sqlite(path):
    """An engine whose connections give up at once on a locked file (busy timeout 0), so
    any write that met another in SQLite itself fails instead of waiting."""
    engine = make_engine(f"sqlite:///{path}")

    @event.listens_for(engine, "connect")
    def _no_busy_wait(dbapi_conn, _record) -> None:  # type: ignore[no-untyped-def]
        dbapi_conn.execute("PRAGMA busy_timeout=0")

    with engine.begin() as conn:
        conn.execute(text("CREATE TABLE rows (writer INTEGER, n INTEGER)"))
    return engine


def test_concurrent_sqlite_writers_of_one_process_never_meet_in_sqlites_lock(tmp_path):
    engine = _engine_that_never_waits_in_sqlite(tmp_path / "queue.db")
    errors: list[BaseException] = []
    start = threading.Barrier(WRITERS)

    def write(writer: int) -> None:
        start.wait()
        try:
            for n in range(EACH):
                with engine.begin() as conn:  # read, then write: a whole transaction
                    conn.execute(text("SELECT count(*) FROM rows")).scalar()
                    conn.execute(text("INSERT INTO rows VALUES (:w, :n)"), {"w": writer, "n": n})
        except BaseException as exc:
            errors.append(exc)

    threads = [threading.Thread(target=write, args=(w,)) for w in range(WRITERS)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    with engine.connect() as conn:
        assert conn.execute(text("SELECT count(*) FROM rows")).scalar() == WRITERS * EACH
    engine.dispose()


def test_a_failed_write_transaction_gives_the_next_writer_its_turn(tmp_path):
    engine = _engine_that_never_waits_in_sqlite(tmp_path / "turns.db")
    with pytest.raises(Exception, match="no such table"):
        with engine.begin() as conn:
            conn.execute(text("INSERT INTO missing VALUES (1)"))
    # Another thread gets the turn (the lock is not re-entrant, so a turn left held
    # would make this wait out the whole queue time-out and fail).
    done = []

    def write_in_thread() -> None:
        with engine.begin() as conn:
            conn.execute(text("INSERT INTO rows VALUES (0, 0)"))
        done.append(True)

    t = threading.Thread(target=write_in_thread)
    t.start()
    t.join()
    assert done == [True]
    assert engine.pool.checkedout() == 0
    engine.dispose()


def test_the_read_only_transactions_take_no_turn(tmp_path):
    engine = _engine_that_never_waits_in_sqlite(tmp_path / "read.db")
    readers = engine.execution_options(read_only=True)
    with engine.begin() as writer:  # holds the write turn throughout
        writer.execute(text("INSERT INTO rows VALUES (1, 1)"))
        seen = []

        def read() -> None:
            with readers.connect() as conn:
                seen.append(conn.execute(text("SELECT count(*) FROM rows")).scalar())

        t = threading.Thread(target=read)
        t.start()
        t.join()
    assert seen == [0]  # read beside the open write, its snapshot before the insert
    engine.dispose()


@pytest.mark.skipif(not hasattr(os, "SCHED_IDLE"), reason="SCHED_IDLE is Linux's")
def test_the_simulation_processes_run_only_on_cycles_nothing_else_wants():
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(1, mp_context=ctx, initializer=_start_pool_process) as pool:
        assert pool.submit(os.sched_getscheduler, 0).result() == os.SCHED_IDLE


@pytest.mark.skipif(not hasattr(os, "SCHED_IDLE"), reason="SCHED_IDLE is Linux's")
def test_the_suite_runs_at_the_simulation_processes_priority_so_it_cannot_starve_them():
    # conftest.pytest_configure: a spawned server's simulations must not wait behind us.
    assert os.sched_getscheduler(0) == os.SCHED_IDLE
    child = subprocess.run(
        [sys.executable, "-c", "import os; print(os.sched_getscheduler(0))"],
        capture_output=True,
        text=True,
        check=True,
    )
    assert int(child.stdout) == os.SCHED_IDLE
