"""A live drive whose sockets are on different worker processes of one server, and one
whose robot's planning process dies.

``influence serve --workers 2`` on PostgreSQL, on the real clock: the page's
socket on one worker (which runs the drive), the motion tracker's and the
experimenter's request for its secret on the other, each told apart by the
worker its answer names. The
positions cross over through LISTEN/NOTIFY, the drive's end crosses back
and closes the tracker's socket, and the stored drive replays exactly: its
robot planned in the planning processes as the closed loop plans.
"""

from __future__ import annotations

import json
import os
import signal
from collections.abc import Iterator
from contextlib import contextmanager
from types import SimpleNamespace

import httpx
import numpy as np
import pytest
from websockets.exceptions import ConnectionClosedOK
from websockets.sync.client import ClientConnection

from bench.served import STARTUP_S
from server import cli
from server.api.services import services_of
from server.bots import free_port, spawn_server, wait_until_up
from server.clock import ManualClock
from server.sim import scenarios
from server.sim.agents import HUMAN
from server.study.config import InPersonConfig
from tests.conftest import LiveServer
from tests.realtime_helpers import (
    experimenter_token,
    make_study,
    participant,
    rows,
    running,
    steps,
    stored_drives,
    until,
    ws,
)

DRONE = scenarios.get("drone")
HIGHWAY = scenarios.get("highway")
TRIES = 60  # connections made to find the other worker (the kernel spreads them)


@contextmanager
def _other_worker(url: str, token: str, path: str, page_worker: str) -> Iterator[ClientConnection]:
    """A tracker socket whose handshake was answered by a worker other than the page's."""
    for _ in range(TRIES):
        with ws(url, token, path) as sock:
            if sock.response.headers["x-worker"] != page_worker:
                yield sock
                return
    raise AssertionError(f"{TRIES} tracker sockets all landed on the page's worker")


def test_a_drive_with_its_page_on_one_worker_and_its_tracker_on_another_is_stored_complete(
    pg_url, capsys
):
    port = free_port()
    server = spawn_server(pg_url, port, workers=2)
    url = f"http://127.0.0.1:{port}"
    try:
        wait_until_up(url, timeout=STARTUP_S)
        make_study(pg_url, name="split", settings=["drone"], trials_per_setting=1,
                   in_person=InPersonConfig(practice_points=None, tracker=True))  # fmt: skip
        admin = experimenter_token(SimpleNamespace(db_url=pg_url, url=url))
        token = participant(url, "split")
        pid = rows(pg_url, token)[0].id
        with ws(url, token) as page:
            page_worker = page.response.headers["x-worker"]
            page.send(json.dumps({"type": "begin"}))
            start = until("start", page)
            # The secret, from the worker that does not run the drive (a fresh connection
            # each time, so the kernel may hand it to either).
            for _ in range(TRIES):
                r = httpx.get(
                    f"{url}/api/admin/studies/split/participants/{pid}/tracker",
                    headers={"authorization": f"Bearer {admin}"},
                )
                assert r.status_code == 200, r.text
                if r.headers["x-worker"] != page_worker:
                    break
            assert r.headers["x-worker"] != page_worker
            suffix = r.json()["path"].removeprefix(f"/ws/p/{token}")
            x0, y = start["state"][HUMAN][:2]
            sent = []
            with _other_worker(url, token, suffix, page_worker) as tracker:
                assert tracker.response.headers["x-worker"] != page_worker
                for k in range(1, 4):
                    x = round(x0 + 0.5 * k, 4)
                    tracker.send(json.dumps({"type": "position", "x": x, "y": y}))
                    sent.append(x)
                    # The page's worker steps the person to where the other worker was told.
                    while until("tick", page)["state"][HUMAN][:2] != [x, y]:
                        pass
                end = until("end", page)
                with pytest.raises(ConnectionClosedOK):  # the end crossed back to its worker
                    tracker.recv(timeout=30)
        assert end["state"]["status"] == "completed"
    finally:
        server.terminate()
        server.wait(timeout=30)
    p, found, _ = rows(pg_url, token)
    assert p.status == "completed" and p.driving_until is None
    ((trial, traj),) = found
    assert traj.complete and trial.outcome["complete"] is True
    assert len(traj.tick_ms) == DRONE.steps
    walked = np.asarray(traj.states)[:, HUMAN, 0].tolist()
    assert all(x in walked for x in sent)
    capsys.readouterr()
    code = cli.main(["replay", "--db", pg_url, "--study", "split", "--json", "--processes", "1"])
    replayed = json.loads(capsys.readouterr().out)
    assert code == 0 and replayed["by_kind"]["live"] == 1 and replayed["differences"] == []


@pytest.mark.parametrize("db_url", ["sqlite"], indirect=True)
def test_a_drive_whose_planning_process_dies_is_stored_incomplete_and_replays_and_the_next_runs(
    db_url, capsys
):
    clock = ManualClock()
    with LiveServer(db_url, clock=clock, trial_processes=True) as live:
        make_study(live.db_url, name="crash", settings=["highway"], trials_per_setting=2,
                   in_person=InPersonConfig(practice_points=None))  # fmt: skip
        token = participant(live.url, "crash")
        with ws(live.url, token) as page:
            page.send(json.dumps({"type": "begin"}))
            until("start", page)
            running(live, token)
            clock.settle()
            steps(clock, HIGHWAY.dt, 10)
            for slot in services_of(live.app).planning._slots:  # every robot's process, killed
                os.kill(slot.process.pid, signal.SIGKILL)
                slot.process.join(timeout=30)
            clock.advance(HIGHWAY.dt)
            lost = until("error", page)
            assert lost["status"] == 503 and "planner stopped" in lost["detail"]
            ((trial, traj),) = stored_drives(live.db_url, token, 1)
            assert not traj.complete and trial.outcome["complete"] is False
            page.send(json.dumps({"type": "begin"}))  # new processes plan the next drive
            assert until("start", page)["index"] == 1
            running(live, token)
            clock.settle()
            steps(clock, HIGHWAY.dt, HIGHWAY.steps - 1, last=True)
            assert until("end", page)["state"]["status"] == "completed"
    capsys.readouterr()
    code = cli.main(["replay", "--db", db_url, "--study", "crash", "--json", "--processes", "1"])
    replayed = json.loads(capsys.readouterr().out)
    assert code == 0 and replayed["by_kind"]["live"] == 2 and replayed["differences"] == []
