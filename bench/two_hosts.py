"""``influence bench hosts``: two hosts rehearsed, the run ``tests/test_two_hosts.py`` checks.

Two ``influence serve`` processes on different ports (two hosts), two workers each,
share one PostgreSQL database and, with ``scheduler``, one Dask cluster that simulates
every trial and one Redis store of simulated trials. In order:

1. a drive runs on the first host while the second starts (the second's start-up sweep
   must leave it alone: it used to store it as cut, and its real end was lost);
2. online bots on both hosts at once;
3. a drive on each host, and the first host killed with SIGKILL during both: the
   survivor's drive runs on, and the killed host's is stored as cut once its heartbeat
   stops;
4. every participant finishes on the survivor.

The report says what each step stored and how long it took; the test asserts on it,
the benchmark prints it.
"""

from __future__ import annotations

import json
import threading
import time
import uuid
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import ExitStack, contextmanager
from typing import Any

import httpx
from sqlalchemy import select
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import ClientConnection, connect

from bench.served import DEADLINE_S, Served, admin_token, wait_for
from server.bots import run_bots
from server.store.db import make_engine, reader_factory, session_factory, transaction
from server.store.models import Participant, Trial
from server.store.studies import open_study

CHEAP = {"horizon": 2, "ce_iterations": 0}  # the rehearsal is about hosts, not planning
LIVE = {
    "name": "two-hosts-live",
    "mode": "in-person",
    "settings": ["highway"],
    "trials_per_setting": 2,
    "questions": [],
    "in_person": {"practice_points": None},
    "conditions": [{"name": "a", "params": CHEAP}],
}
ONLINE = {
    "name": "two-hosts-online",
    "trials_per_setting": 1,
    "conditions": [{"name": "a", "params": CHEAP}, {"name": "b", "params": CHEAP}],
}
BOTS_PER_HOST = 3


def participant(base: str, study: str) -> str:
    """A new participant of ``study``, consented and past the instructions: at a drive."""
    with httpx.Client(base_url=base, timeout=60) as h:
        token = h.post(f"/api/studies/{study}/start", json={"params": {}}).json()["token"]
        h.post(f"/api/p/{token}/consent", json={"request_id": f"c-{token[:10]}", "agree": True})
        h.post(f"/api/p/{token}/instructions", json={"request_id": f"i-{token[:10]}"})
    return token


def _ws(base: str, token: str) -> ClientConnection:
    return connect(f"ws://{base.removeprefix('http://')}/ws/p/{token}", open_timeout=30)


def _until(message_type: str, sock: ClientConnection) -> dict[str, Any]:
    while True:
        msg = json.loads(sock.recv(timeout=DEADLINE_S))
        if msg["type"] == message_type:
            return msg


def _begin(page: ClientConnection) -> None:
    """Start a drive at full throttle and return at its first tick."""
    page.send(json.dumps({"type": "begin"}))
    _until("start", page)
    page.send(json.dumps({"type": "control", "throttle": 1}))
    _until("tick", page)


def drive(url: str, token: str, started: threading.Event | None = None) -> dict[str, Any]:
    """One whole drive at full throttle; its ``end`` message. ``started``: set at a tick."""
    with _ws(url, token) as page:
        _begin(page)
        if started is not None:
            started.set()
        return _until("end", page)


def trials(db: str, token: str) -> list[tuple[int, bool]]:
    """The participant's stored drives: (index, complete)."""
    engine = make_engine(db)
    try:
        with reader_factory(engine)() as s:
            pid = s.scalar(select(Participant.id).where(Participant.token == token))
            found = s.execute(
                select(Trial.index, Trial.outcome).where(Trial.participant_id == pid)
            ).all()
        return sorted((i, bool(outcome["complete"])) for i, outcome in found)
    finally:
        engine.dispose()


@contextmanager
def two_hosts(db: str, scheduler: str = "", store: str = "") -> Iterator[tuple[Served, Served]]:
    """Two servers of two workers on ``db`` (not started), on the cluster and store given."""
    env = {}
    if scheduler:
        env["INFLUENCE_SCHEDULER"] = scheduler
    if store:
        env["INFLUENCE_TRIAL_STORE"] = store
    first, second = Served(db, 2, env), Served(db, 2, env)
    try:
        yield first, second
    finally:
        first.stop()
        second.stop()


def rehearse(a: Served, b: Served) -> dict[str, Any]:
    """The four steps above on two unstarted hosts; what each stored, and its seconds."""
    report: dict[str, Any] = {}
    t0 = time.perf_counter()
    a.start()
    auth = {"authorization": f"Bearer {admin_token(a.db, a.url)}"}
    # A seed of the run's own: a shared trial store (or a cluster) keeps trials across
    # runs, and a study of a seed used before would find its trials simulated already.
    online = {**ONLINE, "seed": int(uuid.uuid4().int % 2**62)}
    for study in (LIVE, online):
        r = httpx.post(f"{a.url}/api/admin/studies", json=study, headers=auth, timeout=60)
        r.raise_for_status()
        engine = make_engine(a.db)
        with transaction(session_factory(engine)) as session:
            open_study(session, study["name"], placeholders_ok=True)
        engine.dispose()

    # 1. A drive running on the first host while the second starts.
    early = participant(a.url, LIVE["name"])
    with ThreadPoolExecutor(1) as pool:
        started = threading.Event()
        end = pool.submit(drive, a.url, early, started)
        if not started.wait(DEADLINE_S):
            raise TimeoutError("the first drive never ticked")
        t = time.perf_counter()
        b.start()  # its start-up sweep runs while the drive does
        report["second_host_start_s"] = round(time.perf_counter() - t, 2)
        report["early_drive_end"] = end.result(timeout=DEADLINE_S)["type"]
    report["early_drive_stored"] = trials(a.db, early)

    # 2. Online participants on both hosts at once.
    t = time.perf_counter()
    with ThreadPoolExecutor(2) as pool:
        runs = list(
            pool.map(
                lambda u: run_bots(u, ONLINE["name"], n=BOTS_PER_HOST, concurrency=3),
                (a.url, b.url),
            )
        )
    report["online"] = {
        "per_host_completed": [r["completed"] for r in runs],
        "errors": sum(r["errors"] for r in runs),
        "choices": sum(r["trials"] for r in runs),
        "wall_s": round(time.perf_counter() - t, 2),
    }

    # 3. A drive on each host; the first host is killed during both.
    cut, kept = participant(a.url, LIVE["name"]), participant(b.url, LIVE["name"])
    with ThreadPoolExecutor(1) as pool:
        started = threading.Event()
        survivor = pool.submit(drive, b.url, kept, started)
        if not started.wait(DEADLINE_S):
            raise TimeoutError("the survivor's drive never ticked")
        with _ws(a.url, cut) as page:
            _begin(page)
            a.kill()
            killed = time.perf_counter()
            try:
                while True:
                    page.recv(timeout=DEADLINE_S)
            except ConnectionClosed:
                report["killed_hosts_socket_closed"] = True
        report["survivors_drive_end"] = survivor.result(timeout=DEADLINE_S)["type"]
    wait_for("the killed host's drive to be cut", lambda: trials(b.db, cut) == [(0, False)])
    report["cut_after_kill_s"] = round(time.perf_counter() - killed, 2)
    report["survivors_drive_stored"] = trials(b.db, kept)

    # 4. Everyone finishes on the survivor, at once.
    with ThreadPoolExecutor(3) as pool:
        lasts = list(pool.map(lambda token: drive(b.url, token), (early, cut, kept)))
    report["finished"] = [last["state"]["step"] for last in lasts]
    report["stored"] = {
        "early": trials(b.db, early), "cut": trials(b.db, cut), "kept": trials(b.db, kept),
    }  # fmt: skip
    report["wall_s"] = round(time.perf_counter() - t0, 1)
    return report


def run(variants: tuple[str, ...] = ("own-processes", "dask")) -> list[dict[str, Any]]:
    """The rehearsal on a throw-away PostgreSQL database per variant: the hosts' own
    simulation processes, or a 2-worker Dask ``LocalCluster`` and Redis shared by both."""
    from bench.server import throwaway_database

    out = []
    for variant in variants:
        with ExitStack() as stack:
            db = stack.enter_context(throwaway_database("postgresql"))
            scheduler = store = ""
            if variant == "dask":
                from distributed import LocalCluster

                cluster = stack.enter_context(
                    LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=None)
                )
                scheduler, store = cluster.scheduler_address, "redis://127.0.0.1:6379/0"
            a, b = stack.enter_context(two_hosts(db, scheduler, store))
            out.append({"variant": variant, **rehearse(a, b)})
    return out
