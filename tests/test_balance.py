"""Counterbalancing among the people who count, over real HTTP on SQLite and PostgreSQL:
conditions and Latin-square rows balanced among completers whatever the declines,
screen-outs and dropouts, slots given back on a time-out, and quotas that close the study."""

from __future__ import annotations

import random
from collections import Counter
from concurrent.futures import ThreadPoolExecutor

import httpx
from sqlalchemy import select

from server.clock import ManualClock
from server.store.db import make_engine, reader_factory, session_factory, transaction
from server.store.models import Condition, Participant, Study
from server.store.studies import create_study
from server.study.config import ConditionConfig, StudyConfig
from server.study.schedule import balance_rows
from tests.conftest import LiveServer
from tests.participant_client import Walker, rid

TIMEOUT_MIN = 30
CONFIG = StudyConfig(
    name="balance",
    conditions=[ConditionConfig(name=n) for n in ("c1", "c2", "c3")],
    trials_per_setting=1,  # three settings: six Latin rows, three trials each
    timeout_minutes=TIMEOUT_MIN,
)


def _make(url: str, config: StudyConfig) -> None:
    engine = make_engine(url)
    with transaction(session_factory(engine)) as s:
        create_study(s, config)
    engine.dispose()


def _take_part(url: str, study: str, i: int, fate: str) -> str:
    with httpx.Client(base_url=url, timeout=120) as http:
        w = Walker(http, study, PROLIFIC_PID=f"p{i}", SESSION_ID=f"s{i}")
        if fate == "decline":
            r = w.post("consent", {"request_id": rid(), "agree": False})
            r.raise_for_status()
            return r.json()["status"]
        w.consent()
        w.instructions()
        if fate == "screen-out":
            while w.step["kind"] == "question":
                w.answer(correct=False)
            return w.state["status"]
        while w.step["kind"] == "question":
            w.answer()
        if fate == "dropout":
            w.trial()  # one trial, then the page is closed for good
            return "left"
        w.finish()
        return w.state["status"]


def _completers(url: str, study: str) -> list[tuple[str, int]]:
    engine = make_engine(url)
    with reader_factory(engine)() as s:
        rows = s.execute(
            select(Condition.name, Participant.latin_row)
            .join(Condition, Participant.condition_id == Condition.id)
            .join(Study, Participant.study_id == Study.id)
            .where(Study.name == study, Participant.status == "completed")
        ).all()
    engine.dispose()
    return [(c, r) for c, r in rows]


def _spread(counts: list[int]) -> int:
    return max(counts) - min(counts)


def test_conditions_and_latin_rows_balance_among_completers_of_90_concurrent_arrivals(db_url):
    # 90 arrivals: 20% decline, 15% are screened out, 10% drop out after a trial, the rest
    # complete. The first 81 arrive concurrently; the dropouts' time-outs pass; the last 9
    # (completers) arrive concurrently too, as the recruiter fills the places given back.
    fates = ["decline"] * 18 + ["screen-out"] * 14 + ["dropout"] * 9 + ["complete"] * 40
    random.Random(17).shuffle(fates)
    fates += ["complete"] * 9
    assert len(fates) == 90
    clock = ManualClock()
    with LiveServer(db_url, clock=clock) as live:
        _make(db_url, CONFIG)
        with ThreadPoolExecutor(max_workers=8) as pool:
            first = list(
                pool.map(lambda a: _take_part(live.url, "balance", *a), enumerate(fates[:81]))
            )
            clock.advance(60 * (TIMEOUT_MIN + 1))
            last = list(
                pool.map(lambda a: _take_part(live.url, "balance", *a), enumerate(fates[81:], 81))
            )
        outcomes = Counter(first + last)
        assert outcomes == {
            "withdrawn": 18, "screened-out": 14, "left": 9, "completed": 49,
        }  # fmt: skip
        completers = _completers(db_url, "balance")
    assert len(completers) == 49
    per_condition = Counter(c for c, _ in completers)
    assert sorted(per_condition) == ["c1", "c2", "c3"]
    assert _spread(list(per_condition.values())) <= 1, per_condition
    rows = balance_rows(CONFIG)
    for condition in ("c1", "c2", "c3"):
        per_row = Counter(r for c, r in completers if c == condition)
        counts = [per_row.get(r, 0) for r in range(rows)]
        assert _spread(counts) <= 1, (condition, counts)


def test_a_quota_closes_the_study_when_every_condition_has_its_completers(db_url):
    config = StudyConfig(
        name="quota",
        conditions=[ConditionConfig(name="a"), ConditionConfig(name="b")],
        settings=["highway"],
        trials_per_setting=1,
        target_per_condition=2,
        full={"code": "FULL-Q"},
    )
    with LiveServer(db_url) as live, httpx.Client(base_url=live.url, timeout=60) as http:
        _make(db_url, config)
        people = [Walker(http, "quota", PROLIFIC_PID=f"q{i}") for i in range(5)]
        for w in people[:4]:
            w.qualify()
        people[4].consent()
        people[4].instructions()
        people[4].answer()
        people[4].answer()  # every place is held: the fifth gets the full exit
        assert people[4].step == {"kind": "done", "outcome": "full"}
        assert people[4].state["content"]["code"] == "FULL-Q"
        # A newcomer is turned away at the link while the places are held ...
        r = http.post("/api/studies/quota/start", json={"params": {"PROLIFIC_PID": "q5"}})
        assert r.status_code == 403 and r.json()["reason"] == "full"
        assert r.json()["exit"]["code"] == "FULL-Q"
        for w in people[:3]:
            w.finish()
        engine = make_engine(db_url)
        with reader_factory(engine)() as s:
            assert s.scalar(select(Study.state).where(Study.name == "quota")) == "open"
        people[3].finish()  # the fourth completer: both conditions have their two
        with reader_factory(engine)() as s:
            assert s.scalar(select(Study.state).where(Study.name == "quota")) == "closed"
        engine.dispose()
        r = http.post("/api/studies/quota/start", json={"params": {"PROLIFIC_PID": "q6"}})
        assert r.status_code == 403 and r.json()["exit"]["code"] == "FULL-Q"
        assert Counter(c for c, _ in _completers(db_url, "quota")) == {"a": 2, "b": 2}


def test_a_quota_place_held_by_a_dropout_is_given_back_after_the_timeout(db_url):
    config = StudyConfig(
        name="back",
        settings=["highway"],
        trials_per_setting=2,
        target_per_condition=1,
        timeout_minutes=TIMEOUT_MIN,
    )
    clock = ManualClock()
    with LiveServer(db_url, clock=clock) as live, httpx.Client(base_url=live.url) as http:
        _make(db_url, config)
        gone = Walker(http, "back", PROLIFIC_PID="gone")
        gone.qualify()
        gone.trial()
        r = http.post("/api/studies/back/start", json={"params": {"PROLIFIC_PID": "next"}})
        assert r.status_code == 403 and r.json()["reason"] == "full"
        clock.advance(60 * (TIMEOUT_MIN + 1))
        taker = Walker(http, "back", PROLIFIC_PID="next")
        taker.qualify()
        assert taker.step == {"kind": "trial", "index": 0, "phase": "clip"}
