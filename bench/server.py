"""``influence bench server``: participants through a real uvicorn, against a bare insert.

A real server (``influence serve``) on a fresh SQLite file (or ``--db``),
bots at several concurrency levels, each bot one participant of a
three-trial study who watches every clip and outcome in real time (the
precomputation of outcomes depends on that time, as it does for people).
The baseline, on the same server in the same run: an endpoint that inserts
one row per request, hammered at the highest concurrency. Afterwards the
database is counted: every acknowledged choice must be stored once.
"""

from __future__ import annotations

import os
import tempfile
import time
import uuid
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import httpx
import numpy as np
from sqlalchemy import func, select

from server.bots import free_port, run_bots, spawn_server, wait_until_up
from server.store.db import make_engine, migrate, session_factory, transaction
from server.store.models import Event, Participant, Study, Trial
from server.store.studies import create_study
from server.study.config import StudyConfig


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
        "trials_per_s": round(len(acked) / wall, 1),
        "trial_p50_ms": round(float(np.percentile(latencies, 50)), 2),
        "trial_p99_ms": round(float(np.percentile(latencies, 99)), 2),
        "errors": errors,
    }, acked


def run(
    db: str | None = None, levels: tuple[int, ...] = (1, 10, 50), watch: float = 1.0
) -> dict[str, Any]:
    tmp = None
    if db is None:
        tmp = tempfile.mkdtemp(prefix="influence-bench-")
        db = f"sqlite:///{tmp}/bench.db"
    study = f"bench-{uuid.uuid4().hex[:8]}"
    migrate(db)
    factory = session_factory(make_engine(db))
    with transaction(factory) as s:
        create_study(s, StudyConfig(name=study, trials_per_setting=1))
    port = free_port()
    url = f"http://127.0.0.1:{port}"
    server = spawn_server(db, port, env={"INFLUENCE_BENCH": "1"})
    try:
        wait_until_up(url)
        out_levels, acked = [], []
        for c in levels:
            r = run_bots(url, study, n=c, concurrency=c, policy="random", watch=watch, acks=True)
            acked += r["acked"]
            out_levels.append(
                {
                    "concurrency": c,
                    "trials_per_s": r["trials_per_s"],
                    "trial_p50_ms": r["p50_ms"],
                    "trial_p99_ms": r["p99_ms"],
                    "clip_p99_ms": r["clip_p99_ms"],
                    "errors": r["errors"],
                    "completed": r["completed"],
                }
            )
        baseline, base_acked = _baseline(url, study, max(levels), 2000)
    finally:
        server.terminate()
        server.wait(timeout=30)
    with factory() as s:
        sid = s.scalar(select(Study.id).where(Study.name == study))
        stored = set(
            s.scalars(select(Trial.request_id).join(Participant).where(Participant.study_id == sid))
        )
        rows = s.scalar(
            select(func.count())
            .select_from(Trial)
            .join(Participant)
            .where(Participant.study_id == sid)
        )
        dup_slots = s.scalar(
            select(func.count()).select_from(
                select(Trial.participant_id, Trial.index)
                .join(Participant)
                .where(Participant.study_id == sid)
                .group_by(Trial.participant_id, Trial.index)
                .having(func.count() > 1)
                .subquery()
            )
        )
        base_stored = set(
            s.scalars(select(Event.request_id).where(Event.study_id == sid, Event.kind == "bench"))
        )
    return {
        "levels": out_levels,
        "baseline": baseline,
        "lost": len(set(acked) - stored) + len(set(base_acked) - base_stored),
        "duplicated": (rows - len(stored)) + dup_slots,
        "acknowledged_choices": len(acked),
        "db": "sqlite" if db.startswith("sqlite") else "postgresql",
        "watch": watch,
        "cpu_count": os.cpu_count(),
    }
