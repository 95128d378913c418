"""``influence bench server``: participants through a real uvicorn, against a bare insert.

For each database (a throw-away SQLite file and a throw-away PostgreSQL database,
or the one ``--db`` names) a real server (``influence serve``), and bots at the
levels 1, 10, 50 and 200 at once: each bot one participant of a three-trial study
who watches every clip and outcome in real time (the precomputation of outcomes
depends on that time, as it does for people). On PostgreSQL the 200 run on
``--workers 2``; every row says its worker count. Each level has its own study, and
after it the database is counted: every acknowledged choice must be stored once
(``lost``, ``duplicated``). Every level runs twice, on servers of each path
(``path``): ``baseline``, the simulation as it was before issue 29 (one trial
a task, each outcome planned alone, in numpy: ``influence serve --trial-batch 0`` with
``INFLUENCE_KERNELS=numpy``), and ``lockstep``, today's (the trials waiting share each
planning call, the hot loops compiled). ``targets``
checks issue 29's aims on the lockstep rows, and ``cpu_ratio`` compares the two paths'
simulation CPU per trial at each level. The insert baseline, on the one-worker
lockstep server: an endpoint that inserts one row per request, hammered at 50 at once.
"""

from __future__ import annotations

import os
import tempfile
import time
import uuid
from collections.abc import Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from typing import Any

import httpx
import numpy as np
from sqlalchemy import create_engine, func, select, text
from sqlalchemy.engine import make_url
from sqlalchemy.orm import Session, sessionmaker

from bench.cpu import ServerCpu, postgresql_cpu_s
from server.bots import free_port, run_bots, spawn_server, wait_until_up
from server.store.db import make_engine, migrate, session_factory, transaction
from server.store.models import Event, Participant, Study, Trial
from server.store.studies import create_study, open_study
from server.study.config import StudyConfig

LEVELS = (1, 10, 50, 200)
# Worker processes per level: SQLite takes one writer, so one worker; PostgreSQL's 200
# run on two (``influence serve --workers 2``), as a study of that size would be served.
WORKERS = {"sqlite": {}, "postgresql": {200: 2}}
# Where the throw-away PostgreSQL databases are made (the tests' server).
PG_SERVER = os.environ.get("INFLUENCE_BENCH_PG", "postgresql://postgres@127.0.0.1:5432/postgres")
BASELINE_CONCURRENCY = 50
# Each path's environment: the baseline is one trial a task, each outcome planned alone,
# in numpy (the code before issue 29); lockstep is today's default.
PATHS: dict[str, dict[str, str]] = {
    "baseline": {"INFLUENCE_TRIAL_BATCH": "0", "INFLUENCE_KERNELS": "numpy"},
    "lockstep": {},
}


def kind_of(url: str) -> str:
    return "sqlite" if url.startswith("sqlite") else "postgresql"


@contextmanager
def throwaway_database(kind: str, server: str = PG_SERVER) -> Iterator[str]:
    """The URL of a new, empty database of ``kind``, deleted afterwards."""
    if kind == "sqlite":
        with tempfile.TemporaryDirectory(prefix="influence-bench-") as tmp:
            yield f"sqlite:///{tmp}/bench.db"
        return
    name = f"influence_bench_{uuid.uuid4().hex[:12]}"
    admin_url = make_url(server).set(drivername="postgresql+psycopg")
    admin = create_engine(admin_url, isolation_level="AUTOCOMMIT")
    try:
        with admin.connect() as conn:
            conn.execute(text(f'CREATE DATABASE "{name}"'))
        try:
            yield admin_url.set(database=name).render_as_string(hide_password=False)
        finally:
            with admin.connect() as conn:
                conn.execute(text(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))
    finally:
        admin.dispose()


def count_stored(
    factory: sessionmaker[Session], study: str, acked: Sequence[str]
) -> dict[str, int]:
    """The study's stored choices against the request ids the server acknowledged.

    ``lost``: acknowledged, not stored. ``duplicated``: stored rows beyond one per
    request id, plus trials stored twice at one participant's index (the schema's
    unique constraints forbid both; this checks that they held). ``unacknowledged``:
    stored, never acknowledged (a bot that gave up after the commit; not an error).
    """
    with factory() as s:
        in_study = select(Participant.id).where(
            Participant.study_id == select(Study.id).where(Study.name == study).scalar_subquery()
        )
        ids = list(s.scalars(select(Trial.request_id).where(Trial.participant_id.in_(in_study))))
        slots_twice = s.scalar(
            select(func.count()).select_from(
                select(Trial.participant_id, Trial.index)
                .where(Trial.participant_id.in_(in_study))
                .group_by(Trial.participant_id, Trial.index)
                .having(func.count() > 1)
                .subquery()
            )
        )
    stored, acknowledged = set(ids), set(acked)
    return {
        "lost": len(acknowledged - stored),
        "duplicated": len(ids) - len(stored) + int(slots_twice or 0),
        "unacknowledged": len(stored - acknowledged),
    }


def _baseline(
    url: str, study: str, concurrency: int, requests: int
) -> tuple[dict[str, Any], list[str]]:
    latencies: list[float] = []
    acked: list[str] = []
    errors = 0
    limits = httpx.Limits(max_connections=concurrency + 4)
    with httpx.Client(base_url=url, timeout=60, limits=limits) as client:

        def one(_: int) -> None:
            nonlocal errors
            rid = uuid.uuid4().hex
            t0 = time.perf_counter()
            try:
                r = client.post("/bench/insert", json={"study": study, "request_id": rid})
                r.raise_for_status()
            except httpx.HTTPError:
                errors += 1
                return
            latencies.append(1e3 * (time.perf_counter() - t0))
            acked.append(rid)

        t0 = time.perf_counter()
        with ThreadPoolExecutor(max_workers=concurrency) as pool:
            list(pool.map(one, range(requests)))
        wall = time.perf_counter() - t0
    return {
        "concurrency": concurrency,
        "inserts_per_s": round(len(acked) / wall, 1),
        "insert_p50_ms": round(float(np.percentile(latencies, 50)), 2),
        "insert_p99_ms": round(float(np.percentile(latencies, 99)), 2),
        "errors": errors,
    }, acked


def _cpu(server: ServerCpu, kind: str) -> dict[str, float]:
    serving, beside = server.read()
    bots = sum(os.times()[:2])  # this process's threads: the bots
    out = {"serving": serving, "simulation": beside, "bots": bots}
    if kind == "postgresql":
        out["postgresql"] = postgresql_cpu_s()
    return out


def _study(factory: sessionmaker[Session], prefix: str) -> str:
    """A new open study. Its seed is its own: studies of one seed give arrival ``i`` the
    same trials, and a level would find the trials of the levels before it (and of the
    warm-up) in the server's cache instead of simulating them."""
    study = f"{prefix}-{uuid.uuid4().hex[:8]}"
    seed = int(uuid.uuid4().int % 2**62)
    with transaction(factory) as s:
        create_study(s, StudyConfig(name=study, trials_per_setting=1, seed=seed))
        open_study(s, study, placeholders_ok=True)  # bots take it, paid by no code
    return study


def _warm_up(url: str, factory: sessionmaker[Session]) -> None:
    """One participant through a study of its own before anything is measured: the
    server's simulation and planning processes start (imports, first plans) outside
    every level's CPU and latencies, as they would have long before a study's launch."""
    r = run_bots(url, _study(factory, "bench-warm-up"), n=2, concurrency=2)
    if r["errors"]:
        raise RuntimeError(f"the warm-up participants failed: {r['error_messages']}")


def _level(
    url: str,
    factory: sessionmaker[Session],
    concurrency: int,
    watch: float,
    cpu: ServerCpu,
    kind: str,
    pace: str = "fixed",
) -> dict[str, Any]:
    study = _study(factory, f"bench-{concurrency}")
    before = _cpu(cpu, kind)
    r = run_bots(
        url, study, n=concurrency, concurrency=concurrency, watch=watch, acks=True, pace=pace
    )
    after = _cpu(cpu, kind)
    per_trial = {k: round(1e3 * (after[k] - before[k]) / max(r["trials"], 1), 1) for k in before}
    return {
        "concurrency": concurrency,
        "choice_p50_ms": r["p50_ms"],
        "choice_p99_ms": r["p99_ms"],
        "clip_p50_ms": r["clip_p50_ms"],
        "clip_p99_ms": r["clip_p99_ms"],
        "slowest_choices": r["slowest_choices"],
        "errors": r["errors"],
        **count_stored(factory, study, r["acked"]),
        "completed": r["completed"],
        "choices": r["trials"],
        "retries": r["retries"],
        "trials_per_s": r["trials_per_s"],
        "wall_s": r["wall_s"],
        # Where the CPU went, per trial (a clip, a choice and the steps around them, and
        # the trial's simulation): the server's event loops and threads, its simulation
        # processes, PostgreSQL's processes (the whole server's), the bots' client.
        "cpu_ms_per_trial": per_trial,
        "error_messages": r["error_messages"],
    }


def _serve(db: str, workers: int, path: str) -> tuple[Any, str]:
    port = free_port()
    url = f"http://127.0.0.1:{port}"
    env = {"INFLUENCE_BENCH": "1", **PATHS[path]}
    server = spawn_server(db, port, workers=workers, env=env)
    try:
        wait_until_up(url)
    except Exception:
        server.terminate()
        raise
    return server, url


def bench_database(
    db: str,
    levels: Sequence[int],
    watch: float,
    paths: Sequence[str] = tuple(PATHS),
    pace: str = "fixed",
) -> dict[str, Any]:
    """Every level on ``db`` for each path (grouped by worker count, one server each),
    then the insert baseline."""
    kind = kind_of(db)
    migrate(db)
    engine = make_engine(db)
    factory = session_factory(engine)
    per_workers: dict[int, list[int]] = {}
    for c in levels:
        per_workers.setdefault(WORKERS[kind].get(c, 1), []).append(c)
    rows, baseline = [], None
    try:
        for path in paths:
            for workers in sorted(per_workers):
                server, url = _serve(db, workers, path)
                cpu = ServerCpu(server.pid, workers)
                insert = workers == 1 and path == paths[-1]
                try:
                    _warm_up(url, factory)
                    for c in per_workers[workers]:
                        level = _level(url, factory, c, watch, cpu, kind, pace)
                        rows.append({"db": kind, "path": path, "workers": workers, **level})
                    if insert:
                        study = _study(factory, "bench-insert")
                        baseline, acked = _baseline(url, study, BASELINE_CONCURRENCY, 1000)
                finally:
                    server.terminate()
                    server.wait(timeout=60)
                if insert:
                    with factory() as s:
                        stored = set(
                            s.scalars(select(Event.request_id).where(Event.kind == "bench"))
                        )
                    baseline = {"db": kind, **baseline, "lost": len(set(acked) - stored)}
    finally:
        engine.dispose()
    rows.sort(key=lambda r: (r["concurrency"], r["path"]))
    return {"rows": rows, "baseline": baseline}


# Issue 29's aims, on the lockstep rows: (level, database or None for both, column, bound).
AIMS = (
    (50, None, "clip_p99_ms", 500.0),
    (200, "postgresql", "clip_p99_ms", 5000.0),
    (50, None, "choice_p99_ms", 100.0),
    (200, None, "choice_p99_ms", 250.0),
)


def cpu_ratios(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per database and level, lockstep's simulation CPU per trial over the baseline's."""
    by = {(r["db"], r["concurrency"], r["path"]): r for r in rows}
    out = []
    for (db, level, path), row in sorted(by.items()):
        base = by.get((db, level, "baseline"))
        if path != "lockstep" or base is None:
            continue
        b, n = base["cpu_ms_per_trial"]["simulation"], row["cpu_ms_per_trial"]["simulation"]
        out.append({
            "db": db, "concurrency": level, "baseline_ms": b, "lockstep_ms": n,
            "ratio": round(n / b, 3) if b else None,
        })  # fmt: skip
    return out


def targets(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Each aim against the lockstep row it is about (``met`` None: that row was not run)."""
    out = []
    for level, db, column, bound in AIMS:
        for row in rows:
            if row["path"] != "lockstep" or row["concurrency"] != level:
                continue
            if db is not None and row["db"] != db:
                continue
            value = row[column]
            out.append({
                "db": row["db"], "concurrency": level, "measure": column, "below": bound,
                "value": value, "met": value < bound,
            })  # fmt: skip
    return out


def run(
    db: str | None = None,
    levels: Sequence[int] = LEVELS,
    watch: float = 1.0,
    databases: Sequence[str] = ("sqlite", "postgresql"),
    paths: Sequence[str] = tuple(PATHS),
    pace: str = "fixed",
) -> dict[str, Any]:
    """The levels on ``db``, or on a throw-away database of each of ``databases``, for
    each path; ``pace``: the bots' (``server.bots.PACES``)."""
    unknown = set(paths) - set(PATHS)
    if unknown:
        raise ValueError(f"unknown paths {sorted(unknown)}; they are {', '.join(PATHS)}")
    t0 = time.perf_counter()
    results = []
    if db is not None:
        results.append(bench_database(db, levels, watch, paths, pace))
    else:
        for kind in databases:
            with throwaway_database(kind) as url:
                results.append(bench_database(url, levels, watch, paths, pace))
    rows = [row for r in results for row in r["rows"]]
    return {
        "rows": rows,
        "cpu_ratio": cpu_ratios(rows),
        "targets": targets(rows),
        "baseline": [r["baseline"] for r in results if r["baseline"]],
        "errors": sum(r["errors"] for r in rows),
        "lost": sum(r["lost"] for r in rows),
        "duplicated": sum(r["duplicated"] for r in rows),
        "watch": watch,
        "pace": pace,
        "cpu_count": os.cpu_count(),
        "wall_s": round(time.perf_counter() - t0, 1),
    }
