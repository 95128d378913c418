"""What an anonymous arrival costs, over real HTTP on both databases: nothing at all for
opening the link, no simulation until the questions are passed, a bounded simulation
queue (503 with Retry-After past it), and no condition slot for someone who never
gets past the consent form."""

from __future__ import annotations

import threading
import time
from concurrent.futures import ThreadPoolExecutor

import httpx
from sqlalchemy import func, select

from server.api.services import services_of
from server.clock import ManualClock
from server.store.db import make_engine, reader_factory, session_factory, transaction
from server.store.models import Event, Participant, Trial
from server.store.participants import CONSENT_MINUTES
from server.study.config import ConditionConfig, StudyConfig
from server.study.precompute import TrialCache
from tests.conftest import LiveServer
from tests.participant_client import Walker
from tests.studies import create_open_study


def _make(url: str, config: StudyConfig) -> None:
    engine = make_engine(url)
    with transaction(session_factory(engine)) as s:
        create_open_study(s, config)
    engine.dispose()


def test_opening_the_link_stores_nothing_and_an_arrival_is_simulated_only_once_qualified(
    http, live
):
    cache = services_of(live.app).trials
    for _ in range(20):  # link previews, scanners, a link opened twice: GETs only
        r = http.get("/s/demo", params={"PROLIFIC_PID": "peek"}, follow_redirects=False)
        assert r.status_code == 200 and r.headers["content-type"].startswith("text/html")
    engine = make_engine(live.db_url)
    with reader_factory(engine)() as s:
        assert s.scalar(select(func.count()).select_from(Participant)) == 0
        assert s.scalar(select(func.count()).select_from(Event).where(Event.kind == "started")) == 0
    engine.dispose()
    Walker(http, "demo")
    person = Walker(http, "demo", PROLIFIC_PID="real")
    person.consent()
    person.instructions()
    assert (cache.known, cache.pending) == (0, 0)  # no simulation before the questions
    person.answer()
    person.answer()  # passed: its first trial is simulated before the page asks for it
    assert cache.known == 1
    live_drive = Walker(http, "demo-driving", PROLIFIC_PID="driver")
    live_drive.qualify()  # a live drive is not simulated ahead
    assert cache.known == 1


def _wait(until, what: str) -> None:  # type: ignore[no-untyped-def]
    deadline = time.monotonic() + 60
    while not until():
        if time.monotonic() > deadline:
            raise AssertionError(f"waited in vain for {what}")
        time.sleep(0.02)


def test_a_full_simulation_queue_answers_503_with_retry_after_and_stores_nothing(db_url):
    # One simulation worker, held busy until the test lets it go: the queue stays as it is.
    pool, gate = ThreadPoolExecutor(max_workers=1), threading.Event()
    pool.submit(gate.wait)
    cache = TrialCache(workers=1, max_pending=2, pool=pool)
    try:
        with LiveServer(db_url, trials=cache) as live, httpx.Client(base_url=live.url) as http:
            first, second, third = (Walker(http, "demo", PROLIFIC_PID=n) for n in "abc")
            for w in (first, second, third):
                w.qualify()
            assert cache.pending == 2  # two warmed; the third found the queue full
            clip = http.get(f"/api/p/{third.token}/trial")
            assert clip.status_code == 503 and "busy" in clip.json()["detail"]
            assert 1 <= int(clip.headers["retry-after"]) <= 30
            choice = third.post(
                "choice", {"request_id": "r" * 16, "trial": 0, "choice": "pass", "reaction_ms": 9}
            )
            assert choice.status_code == 503
            assert third.refresh()["step"] == {"kind": "trial", "index": 0, "phase": "clip"}
            gate.set()
            _wait(lambda: cache.pending == 0, "the queue to drain")
            third.trial("pass", request_id="r" * 16)  # the same request, now answered
            assert third.outcomes[0]["trial"] == 0
        engine = make_engine(db_url)
        with reader_factory(engine)() as s:
            assert s.scalar(select(func.count()).select_from(Trial)) == 1
        engine.dispose()
    finally:
        gate.set()
        pool.shutdown()


def test_an_arrival_left_at_the_consent_form_holds_no_slot_and_soon_stops_counting(db_url):
    clock = ManualClock()
    with LiveServer(db_url, clock=clock) as live, httpx.Client(base_url=live.url) as http:
        conditions = [ConditionConfig(name="c1"), ConditionConfig(name="c2")]
        _make(db_url, StudyConfig(name="slots", conditions=conditions, timeout_minutes=60))
        real = Walker(http, "slots", PROLIFIC_PID="real")
        real.qualify()
        Walker(http, "slots")  # opened, and left at the consent form
        later = Walker(http, "slots", PROLIFIC_PID="later")
        later.qualify()
        clock.advance(60 * (CONSENT_MINUTES + 1))
        Walker(http, "slots", PROLIFIC_PID="after")
        engine = make_engine(db_url)
        with reader_factory(engine)() as s:
            people = s.execute(
                select(
                    Participant.external_id, Participant.status, Participant.condition_id
                ).order_by(Participant.arrival)
            ).all()
            released = s.scalars(select(Event.data).where(Event.kind == "timed-out")).all()
        engine.dispose()
        (_, _, c_real), (left, status, c_left), (_, _, c_later), _ = people
        # The one who left never held a condition, so the next to qualify took the other
        # one; after CONSENT_MINUTES they stop counting as active (the consented do not).
        assert left is None and c_left is None and c_later != c_real
        assert status == "timed-out" and [d["from"] for d in released] == ["started"]
        assert real.refresh()["status"] == "in-progress"
