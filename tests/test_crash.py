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
import threading
from collections.abc import Iterator
from typing import Any

import httpx
import pytest
from sqlalchemy import func, select
from websockets.exceptions import ConnectionClosed

from bench.served import DEADLINE_S, Served, admin_token, wait_for
from server.bots import run_bots
from server.store.db import make_engine, reader_factory
from server.store.models import Participant, Study, Trial
from server.study.steps import DriveStep
from tests.conftest import _throwaway_postgresql
from tests.realtime_helpers import participant, rows, until, ws
from tests.studies import open_now

STUDY = {
    "name": "crash",
    "trials_per_setting": 1,  # 3 settings: 3 trials a participant
    # Cheap planning: the test is about what was acknowledged, not what the robot does.
    "conditions": [{"name": n, "params": {"horizon": 2, "ce_iterations": 0}} for n in "ab"],
}
BOTS, AT_ONCE, TRIALS = 6, 3, 3
KILL_AT = (3, 8, 13)  # stored trials (of 18) at which the server is killed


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
    token = admin_token(served.db, served.url)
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
            wait_for(f"{at} stored trials", lambda at=at: _stored(readers) >= at)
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
    token = admin_token(served.db, served.url)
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
    # Once the killed server's heartbeat is old, the restarted one stores the cut drive as
    # incomplete and the participant moves on.
    wait_for("the cut drive to be stored", lambda: rows(served.db, who)[0].driving_until is None)
    p, found, events = rows(served.db, who)
    assert p.step == DriveStep(index=1) and p.driving_until is None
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
