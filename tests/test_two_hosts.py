"""Two hosts rehearsed: two ``influence serve`` processes on different ports, two workers
each, sharing one PostgreSQL database (and, in one variant, one Dask cluster that
simulates every trial), and one of them killed with SIGKILL.

A server that starts while another runs must leave the other's live drives alone (it
used to store a running drive as cut, and the drive's real end was then lost); bots on
both hosts complete; and once the killed host's heartbeat stops, the survivor stores the
killed host's drive as incomplete while its own drive runs on, and every participant
completes on the survivor.
"""

from __future__ import annotations

import contextlib
import json
import threading
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import httpx
import pytest
from websockets.exceptions import ConnectionClosed

from server.bots import run_bots
from tests.conftest import _throwaway_postgresql
from tests.realtime_helpers import participant, rows, until, ws
from tests.served import DEADLINE_S, Served, admin_token, wait_for
from tests.studies import open_now

CHEAP = {"horizon": 2, "ce_iterations": 0}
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


def _drive(url: str, token: str, started: threading.Event | None = None) -> dict[str, Any]:
    """One whole drive at full throttle; its ``end`` message. ``started``: set at a tick."""
    with ws(url, token) as page:
        page.send(json.dumps({"type": "begin"}))
        until("start", page)
        page.send(json.dumps({"type": "control", "throttle": 1}))
        until("tick", page)
        if started is not None:
            started.set()
        return until("end", page)


def _trials(db: str, token: str) -> list[tuple[int, bool]]:
    _, found, _ = rows(db, token)
    return sorted((t.index, bool(t.outcome["complete"])) for t, _ in found)


@pytest.fixture(params=["own-processes", "dask"])
def hosts(request):  # type: ignore[no-untyped-def]
    """Two hosts on one throw-away database; with ``dask``, both send their trials to one
    2-worker ``LocalCluster`` (``--scheduler``), which is yielded too (else None)."""
    with contextlib.ExitStack() as stack:
        url = stack.enter_context(_throwaway_postgresql())
        env, cluster = {}, None
        if request.param == "dask":
            distributed = pytest.importorskip("distributed")
            cluster = stack.enter_context(
                distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                         dashboard_address=None)
            )  # fmt: skip
            env = {"INFLUENCE_SCHEDULER": cluster.scheduler_address}
        first, second = Served(url, 2, env), Served(url, 2, env)
        try:
            yield first, second, cluster
        finally:
            first.stop()
            second.stop()


def test_two_hosts_share_a_database_and_only_a_killed_hosts_drives_are_cut(hosts):
    a, b, cluster = hosts
    a.start()
    auth = {"authorization": f"Bearer {admin_token(a.db, a.url)}"}
    for study in (LIVE, ONLINE):
        r = httpx.post(f"{a.url}/api/admin/studies", json=study, headers=auth, timeout=60)
        assert r.status_code == 201, r.text
        open_now(a.db, study["name"])

    # A drive running on the first host while the second starts: stored once, complete.
    early = participant(a.url, LIVE["name"])
    with ThreadPoolExecutor(1) as pool:
        started = threading.Event()
        end = pool.submit(_drive, a.url, early, started)
        assert started.wait(DEADLINE_S)
        b.start()  # its start-up sweep runs while the drive does
        end = end.result(timeout=DEADLINE_S)
    assert end["type"] == "end"  # sent only for a drive that ran to its end
    assert _trials(a.db, early) == [(0, True)]

    # Online participants on both hosts at once all complete.
    with ThreadPoolExecutor(2) as pool:
        runs = list(
            pool.map(lambda u: run_bots(u, ONLINE["name"], n=3, concurrency=3), (a.url, b.url))
        )
    assert [r["errors"] for r in runs] == [0, 0]
    assert [r["completed"] for r in runs] == [3, 3]
    if cluster is not None:  # the cluster simulated them: 6 people, 3 trials each
        simulated = cluster.scheduler.task_prefixes["simulate_trial"]
        assert simulated.state_counts["memory"] >= 6 * 3

    # A drive on each host; the first host is killed during both.
    cut, kept = participant(a.url, LIVE["name"]), participant(b.url, LIVE["name"])
    with ThreadPoolExecutor(1) as pool:
        started = threading.Event()
        survivor = pool.submit(_drive, b.url, kept, started)
        assert started.wait(DEADLINE_S)
        with ws(a.url, cut) as page:
            page.send(json.dumps({"type": "begin"}))
            until("start", page)
            page.send(json.dumps({"type": "control", "throttle": 1}))
            until("tick", page)
            a.kill()
            with pytest.raises(ConnectionClosed):
                while True:
                    page.recv(timeout=DEADLINE_S)
        ran_on = survivor.result(timeout=DEADLINE_S)
    assert ran_on["type"] == "end"  # the survivor's drive ran on
    wait_for("the killed host's drive to be cut", lambda: _trials(b.db, cut) == [(0, False)])
    assert _trials(b.db, kept) == [(0, True)]

    # Everyone finishes on the survivor, at once.
    with ThreadPoolExecutor(3) as pool:
        lasts = list(pool.map(lambda token: _drive(b.url, token), (early, cut, kept)))
    for last in lasts:
        assert last["state"]["step"] == {"kind": "done", "outcome": "completed"}
    assert _trials(b.db, early) == [(0, True), (1, True)]
    assert _trials(b.db, cut) == [(0, False), (1, True)]
    assert _trials(b.db, kept) == [(0, True), (1, True)]
