"""``influence bench realtime``: concurrent live sessions against the server's 10 Hz clock.

A real server (``influence serve``) and, for each level, N sessions driven
at once by a client in another process, each one highway drive of 100
control steps with the robot replanning every step. Two servers: one
worker on a fresh SQLite file (levels 1, 10, 25), and two workers on a
throw-away PostgreSQL database (levels 25, 50), where the kernel spreads
the sessions' sockets over the workers (each row says how). The server's
own tick times (stored with every trajectory) give the tick intervals and
the share of late ticks (started more than 10% of the period after their
deadline); the client's arrival times are reported too, and the CPU time a
step costs in the workers and in the processes beside them. Aims: the p99 tick
interval within 10% of the control period at 10 sessions, and under 1% of
the ticks late at 25.
"""

from __future__ import annotations

import collections
import json
import os
import subprocess
import sys
import tempfile
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np
import psycopg
from sqlalchemy import select

from bench.cpu import ServerCpu
from server.bots import free_port, spawn_server, wait_until_up
from server.sim import scenarios
from server.store.db import make_engine, migrate, reader_factory, session_factory, transaction
from server.store.models import Participant, Trajectory, Trial
from server.store.studies import create_study, open_study
from server.study.config import InPersonConfig, StudyConfig

PG_SERVER = "postgresql://postgres@127.0.0.1:5432/postgres"


def _stats(intervals: np.ndarray, period_ms: float) -> dict[str, float]:
    return {
        "p50_ms": round(float(np.percentile(intervals, 50)), 2),
        "p99_ms": round(float(np.percentile(intervals, 99)), 2),
        "max_ms": round(float(intervals.max()), 2),
        "p99_over_period": round(float(np.percentile(intervals, 99)) / period_ms, 3),
    }


@contextmanager
def _throwaway_postgresql(server: str) -> Iterator[str]:
    """A fresh database on the PostgreSQL server at ``server``, dropped afterwards."""
    name = f"influence_bench_{uuid.uuid4().hex[:12]}"
    with psycopg.connect(server, autocommit=True) as conn:
        conn.execute(f'CREATE DATABASE "{name}"')
    base = server.rsplit("/", 1)[0].replace("postgresql://", "postgresql+psycopg://", 1)
    try:
        yield f"{base}/{name}"
    finally:
        with psycopg.connect(server, autocommit=True) as conn:
            conn.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')


def _measure(db: str, workers: int, levels: tuple[int, ...], kind: str) -> list[dict[str, Any]]:
    """One server of ``workers`` on ``db``; a row per level of simultaneous sessions."""
    study = f"rt-{uuid.uuid4().hex[:8]}"
    migrate(db)
    engine = make_engine(db)
    with transaction(session_factory(engine)) as s:
        create_study(
            s,
            StudyConfig(
                name=study,
                mode="in-person",
                settings=["highway"],
                trials_per_setting=1,
                questions=[],
                in_person=InPersonConfig(practice_points=None),
            ),
        )
        open_study(s, study, placeholders_ok=True)  # driven by the benchmark, paid by no code
    period = 1e3 * scenarios.get("highway").dt
    port = free_port()
    url = f"http://127.0.0.1:{port}"
    # The benchmark measures past the default limit of live drives, so it lifts it.
    env = {"INFLUENCE_MAX_LIVE_DRIVES": str(max(levels))}
    server = spawn_server(db, port, workers=workers, env=env)
    out = []
    try:
        wait_until_up(url)
        cpu = ServerCpu(server.pid, workers)
        for n in levels:
            cpu_before = cpu.read()
            done = subprocess.run(
                [sys.executable, "-m", "bench.realtime_client", "--url", url, "--study", study,
                 "--n", str(n)],
                capture_output=True, text=True, timeout=600,
            )  # fmt: skip
            if done.returncode != 0:
                raise RuntimeError(f"the client of {n} sessions failed: {done.stderr[-2000:]}")
            client = json.loads(done.stdout)
            serving, beside = (b - a for a, b in zip(cpu_before, cpu.read(), strict=True))
            with reader_factory(engine)() as s:
                rows = s.execute(
                    select(Trajectory.tick_ms, Trajectory.late_ticks, Trajectory.complete)
                    .join(Trial, Trajectory.trial_id == Trial.id)
                    .join(Participant, Trial.participant_id == Participant.id)
                    .where(Participant.token.in_(client["tokens"]))
                ).all()
            ticks = np.concatenate([np.diff(np.asarray(r[0], float)) for r in rows])
            steps = sum(len(r[0]) for r in rows)
            arrivals = np.concatenate(
                [np.asarray(x, float) for x in client["arrival_intervals_ms"]]
            )
            spread = collections.Counter(client["workers"])
            out.append(
                {
                    "db": kind,
                    "workers": workers,
                    "sessions": n,
                    "sessions_per_worker": sorted(spread.values(), reverse=True),
                    "drives_stored": len(rows),
                    "complete": sum(bool(r[2]) for r in rows),
                    **{f"tick_{k}": v for k, v in _stats(ticks, period).items()},
                    "late_share": round(sum(r[1] for r in rows) / steps, 4),
                    **{f"arrival_{k}": v for k, v in _stats(arrivals, period).items()},
                    # Per control step of one drive: in the workers' event loops, and beside.
                    "cpu_ms_per_tick_workers": round(1e3 * serving / steps, 2),
                    "cpu_ms_per_tick_planning": round(1e3 * beside / steps, 2),
                }
            )
    finally:
        server.terminate()
        server.wait(timeout=30)
        engine.dispose()
    return out


def run(
    levels: tuple[int, ...] = (1, 10, 25),
    db: str | None = None,
    pg: str | None = None,
    pg_levels: tuple[int, ...] = (25, 50),
    pg_workers: int = 2,
) -> dict[str, Any]:
    """``db``: the single worker's database (default a fresh SQLite file); ``pg``: the
    PostgreSQL server the workers' throw-away database is made on (default the local one)."""
    if db is None:
        db = f"sqlite:///{tempfile.mkdtemp(prefix='influence-rt-')}/bench.db"
    out = _measure(db, 1, levels, "postgresql" if db.startswith("postgresql") else "sqlite")
    skipped = None
    try:
        with _throwaway_postgresql(pg or PG_SERVER) as url:
            out += _measure(url, pg_workers, pg_levels, "postgresql")
    except psycopg.OperationalError as exc:  # no PostgreSQL server to use
        skipped = f"no PostgreSQL server at {pg or PG_SERVER}: {exc}"
    at10 = next((r for r in out if r["sessions"] == 10 and r["workers"] == 1), None)
    at25 = next((r for r in out if r["sessions"] == 25 and r["workers"] > 1), None)
    return {
        "period_ms": 1e3 * scenarios.get("highway").dt,
        "levels": out,
        "aim_met_at_10": None if at10 is None else at10["tick_p99_over_period"] <= 1.1,
        "late_under_1pct_at_25_workers": None if at25 is None else at25["late_share"] < 0.01,
        "postgresql_skipped": skipped,
        "cpu_count": os.cpu_count(),
    }
