"""``influence bench realtime``: concurrent live sessions against the server's 10 Hz clock.

A real server (``influence serve``, one worker) on a fresh SQLite file; for
each level, N sessions driven at once by a client in another process, each
one highway drive of 100 control steps with the robot replanning every
step. The server's own tick times (stored with every trajectory) give the
tick intervals and the share of late ticks (started more than 10% of the
period after their deadline); the client's arrival times are reported too.
Aim: the p99 tick interval within 10% of the control period at 10 sessions.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import uuid
from typing import Any

import numpy as np
from sqlalchemy import select

from server.bots import free_port, spawn_server, wait_until_up
from server.sim import scenarios
from server.store.db import make_engine, migrate, reader_factory, session_factory, transaction
from server.store.models import Participant, Trajectory, Trial
from server.store.studies import create_study
from server.study.config import InPersonConfig, StudyConfig


def _stats(intervals: np.ndarray, period_ms: float) -> dict[str, float]:
    return {
        "p50_ms": round(float(np.percentile(intervals, 50)), 2),
        "p99_ms": round(float(np.percentile(intervals, 99)), 2),
        "max_ms": round(float(intervals.max()), 2),
        "p99_over_period": round(float(np.percentile(intervals, 99)) / period_ms, 3),
    }


def run(levels: tuple[int, ...] = (1, 10, 25), db: str | None = None) -> dict[str, Any]:
    if db is None:
        db = f"sqlite:///{tempfile.mkdtemp(prefix='influence-rt-')}/bench.db"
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
    period = 1e3 * scenarios.get("highway").dt
    port = free_port()
    url = f"http://127.0.0.1:{port}"
    # The benchmark measures past the default limit of live drives, so it lifts it.
    server = spawn_server(db, port, env={"INFLUENCE_MAX_LIVE_DRIVES": str(max(levels))})
    out = []
    try:
        wait_until_up(url)
        for n in levels:
            done = subprocess.run(
                [
                    sys.executable,
                    "-m",
                    "bench.realtime_client",
                    "--url",
                    url,
                    "--study",
                    study,
                    "--n",
                    str(n),
                ],
                capture_output=True,
                text=True,
                timeout=600,
                check=True,
            )
            client = json.loads(done.stdout)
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
            out.append(
                {
                    "sessions": n,
                    "drives_stored": len(rows),
                    "complete": sum(bool(r[2]) for r in rows),
                    **{f"tick_{k}": v for k, v in _stats(ticks, period).items()},
                    "late_share": round(sum(r[1] for r in rows) / steps, 4),
                    **{f"arrival_{k}": v for k, v in _stats(arrivals, period).items()},
                }
            )
    finally:
        server.terminate()
        server.wait(timeout=30)
        engine.dispose()
    at10 = next((r for r in out if r["sessions"] == 10), None)
    return {
        "period_ms": period,
        "levels": out,
        "aim_met_at_10": None if at10 is None else at10["tick_p99_over_period"] <= 1.1,
        "cpu_count": os.cpu_count(),
    }
