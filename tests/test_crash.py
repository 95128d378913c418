"""The server killed mid-run (SIGKILL to its whole process group) and restarted.

``influence serve`` runs in a process group of its own, so one signal ends
the parent, its workers and their simulation processes at once, as a
machine losing power would. The bots retry every request with the same
request id until some server answers; once all have finished, the database
must hold exactly what the server acknowledged: every confirmed choice once,
as it was confirmed, and every participant completed.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import httpx
import pytest
from sqlalchemy import func, select
from websockets.exceptions import ConnectionClosed

from server.bots import free_port, run_bots, wait_until_up
from server.store.db import make_engine, reader_factory
from server.store.models import Participant, Study, Trial
from tests.conftest import _throwaway_postgresql
from tests.realtime_helpers import participant, rows, until, ws
from tests.studies import open_now

PASSWORD = "correct horse battery"
STUDY = {
    "name": "crash",
    "trials_per_setting": 1,  # 3 settings: 3 trials a participant
    "conditions": [{"name": "a"}, {"name": "b"}],
}
BOTS, AT_ONCE, TRIALS = 6, 3, 3
KILL_AT = (3, 8, 13)  # stored trials (of 18) at which the server is killed
DEADLINE_S = 180.0  # for everything one condition waits for; never reached on a working server


def _until(what: str, done: Callable[[], bool], deadline_s: float = DEADLINE_S) -> None:
    deadline = time.monotonic() + deadline_s
    while not done():
        if time.monotonic() > deadline:
            raise AssertionError(f"waited {deadline_s:.0f} s for {what}")
        time.sleep(0.05)


class Served:
    """``influence serve`` in its own process group, killed and restarted on one port."""

    def __init__(self, db: str, workers: int) -> None:
        self.db, self.workers = db, workers
        self.port = free_port()
        self.proc: subprocess.Popen[bytes] | None = None
        self.kills = 0

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def start(self) -> None:
        cmd = [
            sys.executable, "-m", "server.cli", "serve", "--db", self.db,
            "--port", str(self.port), "--workers", str(self.workers), "--log-level", "warning",
        ]  # fmt: skip
        self.proc = subprocess.Popen(
            cmd, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
        )
        wait_until_up(self.url, timeout=DEADLINE_S)

    def kill(self) -> None:
        """SIGKILL to every process of the server's group; returns once all are gone."""
        assert self.proc is not None
        group = self.proc.pid  # the group's leader: its id is the group's
        os.killpg(group, signal.SIGKILL)
        self.proc.wait()
        _until("every process of the killed server to end", lambda: not _alive(group))
        self.kills += 1

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait()


def _alive(group: int) -> bool:
    try:
        os.killpg(group, 0)
    except ProcessLookupError:
        return False
    return True


def _admin_token(db: str, url: str) -> str:
    """An admin account made with ``influence admin create``, and its token."""
    subprocess.run(
        [sys.executable, "-m", "server.cli", "admin", "create", "--db", db,
         "--username", "ada", "--password-stdin", "--admin"],
        input=f"{PASSWORD}\n", text=True, check=True, capture_output=True,
    )  # fmt: skip
    # Signing in runs scrypt: on a loaded machine it takes longer than httpx's 5 s default.
    r = httpx.post(
        f"{url}/api/admin/token", json={"username": "ada", "password": PASSWORD}, timeout=60
    )
    r.raise_for_status()
    return r.json()["token"]


def _stored(readers: Any) -> int:
    with readers() as s:
        return s.scalar(
            select(func.count(Trial.id))
            .join(Participant, Participant.id == Trial.participant_id)
            .join(Study, Study.id == Participant.study_id)
            .where(Study.name == STUDY["name"])
        )


@pytest.fixture(params=[("sqlite", 1), ("postgresql", 2)], ids=["sqlite", "postgresql-2-workers"])
def served(request: pytest.FixtureRequest, tmp_path) -> Iterator[Served]:
    kind, workers = request.param
    if kind == "sqlite":
        server = Served(f"sqlite:///{tmp_path / 'crash.db'}", workers)
        try:
            yield server
        finally:
            server.stop()
        return
    with _throwaway_postgresql() as url:
        server = Served(url, workers)
        try:
            yield server
        finally:
            server.stop()


def test_bots_finish_through_server_kills_and_the_database_holds_exactly_what_was_acknowledged(
    served,
):
    served.start()
    token = _admin_token(served.db, served.url)
    auth = {"authorization": f"Bearer {token}"}
    assert (
        httpx.post(
            f"{served.url}/api/admin/studies", json=STUDY, headers=auth, timeout=60
        ).status_code
        == 201
    )
    open_now(served.db, STUDY["name"])
    engine = make_engine(served.db)
    readers = reader_factory(engine)
    tally: dict[str, Any] = {}

    def bots() -> None:
        tally.update(run_bots(served.url, "crash", BOTS, AT_ONCE, seed=19, token=token, acks=True))

    running = threading.Thread(target=bots)
    running.start()
    try:
        for at in KILL_AT:
            _until(f"{at} stored trials", lambda at=at: _stored(readers) >= at)
            served.kill()
            served.start()
    finally:
        running.join(timeout=DEADLINE_S)
    assert not running.is_alive()
    assert served.kills == len(KILL_AT)
    # The kills happened mid-run: the bots had to retry, and none gave up.
    assert tally["retries"] > 0
    assert (tally["errors"], tally["error_messages"]) == (0, [])
    assert tally["started"] == tally["completed"] == BOTS

    with readers() as s:
        people = s.scalars(select(Participant).join(Study).where(Study.name == STUDY["name"])).all()
        rows = {
            (p.token, t.request_id): t
            for p in people
            for t in s.scalars(select(Trial).where(Trial.participant_id == p.id))
        }
        assert len(people) == BOTS and {p.status for p in people} == {"completed"}
        confirmed = {(c["token"], c["request_id"]): c for c in tally["confirmed"]}
        # Nothing lost, nothing twice: the stored choices are the acknowledged ones, each once.
        assert len(confirmed) == len(tally["confirmed"]) == BOTS * TRIALS
        assert set(rows) == set(confirmed)
        for key, said in confirmed.items():
            t = rows[key]
            stored = {
                "trial": t.index,
                "setting": t.setting,
                "choice": t.choice,
                "points": t.points,
                "running_score": t.running_score,
                "outcome": t.outcome,
            }
            assert stored == {k: said[k] for k in stored}, key
        for p in people:  # each participant's trials once each, none missing
            indices = sorted(t.index for (token_, _), t in rows.items() if token_ == p.token)
            assert indices == list(range(TRIALS))
    engine.dispose()


LIVE = {
    "name": "crash-live",
    "mode": "in-person",
    "settings": ["highway"],
    "trials_per_setting": 2,
    "questions": [],
    "in_person": {"practice_points": None},
}


def test_a_live_drive_cut_by_a_server_kill_is_stored_incomplete_and_the_next_drive_works(
    served,
):
    served.start()
    token = _admin_token(served.db, served.url)
    auth = {"authorization": f"Bearer {token}"}
    r = httpx.post(f"{served.url}/api/admin/studies", json=LIVE, headers=auth, timeout=60)
    assert r.status_code == 201, r.text
    open_now(served.db, LIVE["name"])
    who = participant(served.url, LIVE["name"])
    with ws(served.url, who) as page:
        page.send(json.dumps({"type": "begin"}))
        assert until("start", page)["index"] == 0
        page.send(json.dumps({"type": "control", "throttle": 1}))
        while until("tick", page)["step"] < 10:  # the drive is under way
            pass
        served.kill()
        with pytest.raises(ConnectionClosed):
            while True:
                page.recv(timeout=DEADLINE_S)
    served.start()
    # The restarted server stored the cut drive as incomplete; the participant moved on.
    p, found, events = rows(served.db, who)
    assert p.step == {"kind": "drive", "index": 1} and p.driving_until is None
    ((trial, traj),) = found
    assert trial.index == 0 and trial.points == 0 and trial.outcome["complete"] is False
    assert not traj.complete and len(traj.states) == 1
    assert "drive-incomplete" in events
    with ws(served.url, who) as page:  # the next drive runs to its end
        page.send(json.dumps({"type": "begin"}))
        assert until("start", page)["index"] == 1
        end = until("end", page)
    assert end["state"]["step"] == {"kind": "done", "outcome": "completed"}
    p, found, _ = rows(served.db, who)
    assert p.status == "completed"
    assert [(t.index, j.complete) for t, j in found] == [(0, False), (1, True)]
