"""Request ids are each participant's own, on SQLite and PostgreSQL, over real HTTP.

A repeated request id answers what the first request did, but only for the
participant who sent it: someone else's id is simply a new request, and
nothing of the other participant ever comes back.
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterator

import httpx
import pytest
from sqlalchemy import select

from server.api.services import services_of
from server.clock import ManualClock
from server.sim import scenarios
from server.store.db import make_engine, reader_factory, session_factory, transaction
from server.store.models import Event, Participant, QuestionResponse, Trial
from server.study.config import ConditionConfig, InPersonConfig, StudyConfig
from tests.conftest import LiveServer
from tests.participant_client import Walker, rid
from tests.realtime_helpers import participant, running, steps, stored_drives, until, ws
from tests.studies import create_open_study

HIGHWAY = scenarios.get("highway")


@pytest.fixture
def server(db_url: str) -> Iterator[LiveServer]:
    with LiveServer(db_url, clock=ManualClock()) as s:
        yield s


def _read(url: str, query):  # type: ignore[no-untyped-def]
    engine = make_engine(url)
    try:
        with reader_factory(engine)() as s:
            rows = s.scalars(query).all()
            s.expunge_all()
            return rows
    finally:
        engine.dispose()


def _trials(url: str, token: str) -> list[Trial]:
    return _read(
        url,
        select(Trial).join(Participant).where(Participant.token == token).order_by(Trial.index),
    )


def _ids(url: str, model, token: str) -> list[str]:  # type: ignore[no-untyped-def]
    """The participant's request ids in ``model``'s table, in the order they were written."""
    q = select(model.request_id).join(Participant, model.participant_id == Participant.id)
    return [r for r in _read(url, q.where(Participant.token == token).order_by(model.id)) if r]


def _trial_rows(url: str, token: str) -> list[tuple]:
    return [(t.id, t.choice, t.points, t.participant_id) for t in _trials(url, token)]


def _make(url: str, config: StudyConfig) -> None:
    engine = make_engine(url)
    with transaction(session_factory(engine)) as s:
        create_open_study(s, config)
    engine.dispose()


def test_replaying_another_participants_request_ids_is_a_new_request_of_ones_own(server):
    with httpx.Client(base_url=server.url, timeout=60) as http:
        a = Walker(http, "demo", PROLIFIC_PID="a")
        a.qualify()
        a_trial = rid()
        a_out = a.trial("yield", request_id=a_trial)
        a_events = _ids(server.db_url, Event, a.token)
        a_answers = _ids(server.db_url, QuestionResponse, a.token)
        a_before = _trial_rows(server.db_url, a.token)

        b = Walker(http, "demo", PROLIFIC_PID="b")
        consent, instructions, *_ = a_events  # a's ids, in the order a wrote them
        r = b.post("consent", {"request_id": consent, "agree": True})
        assert r.status_code == 200 and r.json()["step"] == {"kind": "instructions"}
        r = b.post("instructions", {"request_id": instructions})
        assert r.json()["step"] == {"kind": "question", "index": 0}
        # a answered correctly under this id; b answers wrongly under it, and hears so.
        wrong = r.json()["content"]["options"][-1]
        r = b.post("answer", {"request_id": a_answers[0], "question": "points", "answer": wrong})
        assert r.json()["correct"] is False and r.json()["state"]["step"]["attempts_left"] == 1
        b.state = r.json()["state"]
        b.answer()
        b.answer()
        clip = http.get(f"/api/p/{b.token}/trial").json()
        body = {"request_id": a_trial, "trial": 0, "choice": "pass", "reaction_ms": 400}
        r = b.post("choice", body)
        assert r.status_code == 200, r.text
        b_out = r.json()
    (b_row,) = _trials(server.db_url, b.token)
    # b got b's own trial: b's choice, stored as b's, with b's points from b's clip.
    assert b_row.request_id == a_trial and b_row.choice == "pass"
    assert b_out["choice"] == "pass" and b_out["points"] == b_row.points
    assert b_out["running_score"] == b_row.running_score == b_row.points
    assert b_out["setting"] == clip["setting"] == b_row.setting
    assert b_out != a_out and a_out["choice"] == "yield"
    # and a's trial is as it was.
    assert _trial_rows(server.db_url, a.token) == a_before
    b_answers = _read(
        server.db_url,
        select(QuestionResponse)
        .join(Participant)
        .where(Participant.token == b.token)
        .order_by(QuestionResponse.id),
    )
    assert [q.correct for q in b_answers] == [False, True, True]


def test_a_replay_across_studies_is_a_new_request_not_a_server_error(server):
    other = StudyConfig(
        name="other", trials_per_setting=1, questions=[],
        conditions=[ConditionConfig(name="only-here")],
    )  # fmt: skip
    _make(server.db_url, other)
    with httpx.Client(base_url=server.url, timeout=60) as http:
        a = Walker(http, "demo", PROLIFIC_PID="a")
        a.qualify()
        a_trial = rid()
        a.trial("yield", request_id=a_trial)
        c = Walker(http, "other", PROLIFIC_PID="c")
        c.consent()
        c.instructions()
        http.get(f"/api/p/{c.token}/trial")
        body = {"request_id": a_trial, "trial": 0, "choice": "pass", "reaction_ms": 300}
        r = c.post("choice", body)
        assert r.status_code == 200, r.text
    (row,) = _trials(server.db_url, c.token)
    assert row.condition == "only-here" and row.choice == r.json()["choice"] == "pass"


def test_live_drives_get_random_ids_and_store_whatever_ids_others_use(server):
    clock = services_of(server.app).clock
    live = StudyConfig(
        name="live", mode="in-person", settings=["highway"], trials_per_setting=2,
        questions=[], in_person=InPersonConfig(practice_points=None),
    )  # fmt: skip
    _make(server.db_url, live)
    driver = participant(server.url, "live")
    (driver_id,) = _read(server.db_url, select(Participant.id).where(Participant.token == driver))

    def drive() -> dict:
        with ws(server.url, driver) as page:
            page.send(json.dumps({"type": "begin"}))
            until("start", page)
            running(server, driver)
            clock.settle()
            steps(clock, HIGHWAY.dt, HIGHWAY.steps - 1, last=True)
            return until("end", page)

    drive()
    (first,) = stored_drives(server.db_url, driver, 1)
    # Random, not the guessable live-<participant>-<index> it once was.
    assert re.fullmatch(r"live-[A-Za-z0-9_-]{22}", first[0].request_id)
    with httpx.Client(base_url=server.url, timeout=60) as http:
        other = Walker(http, "demo", PROLIFIC_PID="other")
        other.qualify()
        # The id the driver's next drive would once have had, then the driver's stored one.
        for k, request_id in enumerate([f"live-{driver_id}-1", first[0].request_id]):
            other.trial("pass", request_id=request_id)
            assert other.outcomes[-1]["trial"] == k and other.outcomes[-1]["choice"] == "pass"
    end = drive()
    assert end["state"]["status"] == "completed"
    drives = stored_drives(server.db_url, driver, 2)
    assert [t.index for t, _ in drives] == [0, 1] and all(j.complete for _, j in drives)
    assert [t.participant_id for t in _trials(server.db_url, other.token)] == [
        _read(server.db_url, select(Participant.id).where(Participant.token == other.token))[0]
    ] * 2
