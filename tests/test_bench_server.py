"""The server benchmark's own logic on real databases: its count of lost and duplicated
choices, its throw-away databases, and a whole (unwatched, small) run through a real
``influence serve``. No latency is asserted: the numbers are the benchmark's output."""

from __future__ import annotations

import subprocess
import sys

from sqlalchemy import create_engine, inspect, select, text
from sqlalchemy.engine import make_url

from bench.cpu import ServerCpu
from bench.server import count_stored, run, throwaway_database
from server.store.db import make_engine, session_factory, transaction
from server.store.models import Participant, Trial
from tests.participant_client import Walker, rid


def test_a_small_run_of_both_paths_stores_every_acknowledged_choice_once_on_each_database(
    db_url,
):
    result = run(db=db_url, levels=(3,), watch=0.0)
    rows = {row["path"]: row for row in result["rows"]}
    assert sorted(rows) == ["baseline", "lockstep"]
    for row in rows.values():
        assert row["db"] == ("sqlite" if db_url.startswith("sqlite") else "postgresql")
        assert row["workers"] == 1
        assert (row["errors"], row["completed"], row["choices"]) == (0, 3, 9)
        assert (row["lost"], row["duplicated"], row["unacknowledged"]) == (0, 0, 0)
        # CPU read off the server's processes: its event loop served, its pool simulated.
        cpu = row["cpu_ms_per_trial"]
        assert cpu["serving"] > 0 and cpu["simulation"] > 0
        assert ("postgresql" in cpu) == db_url.startswith("postgresql")
    [ratio] = result["cpu_ratio"]
    simulation = [rows[p]["cpu_ms_per_trial"]["simulation"] for p in ("baseline", "lockstep")]
    assert [ratio["baseline_ms"], ratio["lockstep_ms"]] == simulation
    assert ratio["ratio"] == round(simulation[1] / simulation[0], 3)
    assert result["targets"] == []  # no level the aims are about was run
    [baseline] = result["baseline"]
    assert baseline["errors"] == 0 and baseline["lost"] == 0


def test_count_stored_names_a_lost_a_duplicated_and_an_unacknowledged_choice(http, live):
    person = Walker(http, "demo", PROLIFIC_PID="counted")
    person.qualify()
    acked = rid()
    person.trial(request_id=acked)
    other = Walker(http, "demo", PROLIFIC_PID="unacknowledged")
    other.qualify()
    other.trial()  # stored, but the "bench" below never saw its answer
    factory = session_factory(make_engine(live.db_url))
    assert count_stored(factory, "demo", [acked]) == {
        "lost": 0,
        "duplicated": 0,
        "unacknowledged": 1,
    }
    never_stored = rid()
    assert count_stored(factory, "demo", [acked, never_stored])["lost"] == 1
    # The same acknowledged choice stored a second time, under another participant (the
    # schema's constraints allow only that): counted as a duplicate.
    with transaction(factory) as s:
        stored = s.scalar(select(Trial).where(Trial.request_id == acked))
        holder = s.scalar(
            select(Participant).where(Participant.external_id == "prolific:unacknowledged")
        )
        columns = {c.key: getattr(stored, c.key) for c in inspect(Trial).column_attrs}
        s.add(Trial(**{**columns, "id": None, "participant_id": holder.id, "index": 5}))
    assert count_stored(factory, "demo", [acked])["duplicated"] == 1


def test_a_throwaway_postgresql_database_exists_only_inside_its_block(pg_url):
    server = make_url(pg_url).set(drivername="postgresql+psycopg", database="postgres")
    admin = create_engine(server, isolation_level="AUTOCOMMIT")

    def exists(name: str) -> bool:
        with admin.connect() as conn:
            found = conn.execute(text("SELECT 1 FROM pg_database WHERE datname = :n"), {"n": name})
            return found.scalar() is not None

    with throwaway_database("postgresql", server.render_as_string(hide_password=False)) as url:
        name = make_url(url).database
        assert exists(name)
        engine = make_engine(url)
        with engine.connect() as conn:  # a database the server can use
            assert conn.execute(text("SELECT 1")).scalar() == 1
        engine.dispose()
    assert not exists(name)
    admin.dispose()


CHILD = """
import sys, time
t = time.process_time()
while time.process_time() - t < 0.3:
    pass
print("spun", flush=True)
sys.stdin.read()  # stays, its CPU time readable, until the test lets it go
"""


def test_the_cpu_reading_of_a_process_tree_counts_a_childs_work_beside_the_serving_process():
    runs_child = f"import subprocess, sys; subprocess.run([sys.executable, '-c', {CHILD!r}])"
    parent = subprocess.Popen(
        [sys.executable, "-c", runs_child], stdin=subprocess.PIPE, stdout=subprocess.PIPE
    )
    try:
        assert parent.stdout.readline() == b"spun\n"  # the child has spun, and still runs
        serving, beside = ServerCpu(parent.pid, workers=1).read()
        assert beside >= 0.25  # the child's spin
        assert serving < 0.25  # the parent only waits
    finally:
        parent.stdin.close()
        parent.wait(timeout=60)
