"""Counterbalancing among the people who count, over real HTTP on SQLite and PostgreSQL:
conditions and Latin-square rows balanced among completers whatever the declines,
screen-outs and dropouts, slots given back on a time-out, and quotas that close the study;
in a within-subject design, robot orders and setting orders balanced over the whole design."""

from __future__ import annotations

import random
from collections import Counter
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import httpx
import pytest
from sqlalchemy import select

from server.clock import ManualClock
from server.store.db import make_engine, reader_factory, session_factory, transaction
from server.store.models import Condition, Participant, Study
from server.store.participants import HOLDING
from server.study.config import ConditionConfig, StudyConfig
from server.study.schedule import balance_rows, williams_square
from tests.conftest import LiveServer
from tests.participant_client import Walker, rid
from tests.studies import create_open_study

TIMEOUT_MIN = 30
# Planning is kept cheap (two steps ahead, no refinement): these tests are about who is
# allocated what, not about what the robot does.
CHEAP = {"horizon": 2, "ce_iterations": 0}
CONFIG = StudyConfig(
    name="balance",
    conditions=[ConditionConfig(name=n, params=CHEAP) for n in ("c1", "c2", "c3")],
    trials_per_setting=1,  # three settings: six Latin rows, three trials each
    timeout_minutes=TIMEOUT_MIN,
)


def _make(url: str, config: StudyConfig) -> None:
    engine = make_engine(url)
    with transaction(session_factory(engine)) as s:
        create_open_study(s, config)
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


# Within-subject designs: every participant meets every robot (planned as cheaply).
ROBOTS = {"stack": "stackelberg", "noise": "noise", "belief": "belief-entropy"}


def within_config(robots: int, **overrides: Any) -> StudyConfig:
    """A within-subject study of the first ``robots`` of ``ROBOTS``, three settings."""
    names = list(ROBOTS)[:robots]
    conditions = [ConditionConfig(name=n, planner=ROBOTS[n], params=CHEAP) for n in names]
    design = {
        "name": f"within{robots}",
        "conditions": conditions,
        "within": names,
        "trials_per_setting": 1,  # three settings: six setting orders
        "timeout_minutes": TIMEOUT_MIN,
    }
    return StudyConfig(**(design | overrides))


Met = tuple[str, tuple[str, ...], tuple[str, ...], str]  # status, robots, settings, condition


def met(url: str, study: str) -> list[Met]:
    """What each allocated participant meets, read from their stored schedule: status, the
    robots in order, the settings in order (the first robot's block), their condition."""
    engine = make_engine(url)
    with reader_factory(engine)() as s:
        rows = s.execute(
            select(Participant.status, Participant.schedule, Condition.name)
            .join(Condition, Participant.condition_id == Condition.id)
            .join(Study, Participant.study_id == Study.id)
            .where(Study.name == study)
        ).all()
    engine.dispose()
    out = []
    for status, schedule, condition in rows:
        trials = [t for t in schedule if not t.get("attention")]
        robots = tuple(dict.fromkeys(t["condition"] for t in trials))
        settings = tuple(t["setting"] for t in trials if t["condition"] == robots[0])
        out.append((status, robots, settings, condition))
    return out


def within_run(
    live: LiveServer, config: StudyConfig, clock: ManualClock
) -> tuple[list[Met], list[Met]]:
    """24 completers of a within-subject study, concurrently, with drop-outs: 15 arrive at
    once (2 decline, 1 is screened out, 3 leave after a trial, 9 complete); the leavers'
    time-out passes; 15 more arrive at once and complete. What the 12 who held a place
    before the time-out meet, and what the completers meet."""
    first = ["decline"] * 2 + ["screen-out"] + ["dropout"] * 3 + ["complete"] * 9
    random.Random(len(config.within or ())).shuffle(first)
    with ThreadPoolExecutor(max_workers=6) as pool:
        done = list(pool.map(lambda a: _take_part(live.url, config.name, *a), enumerate(first)))
        assert Counter(done) == {"withdrawn": 2, "screened-out": 1, "left": 3, "completed": 9}
        held = [m for m in met(live.db_url, config.name) if m[0] in HOLDING]
        clock.advance(60 * (TIMEOUT_MIN + 1))
        later = enumerate(["complete"] * 15, len(first))
        fates = set(pool.map(lambda a: _take_part(live.url, config.name, *a), later))
        assert fates == {"completed"}
    return held, [m for m in met(live.db_url, config.name) if m[0] == "completed"]


def _orders(config: StudyConfig, people: list[Met]) -> tuple[dict, dict]:
    """How many of ``people`` meet each robot order and each setting order of the design."""
    assert config.within is not None
    robots = [tuple(config.within[i] for i in r) for r in williams_square(len(config.within))]
    settings = [tuple(config.settings[i] for i in r) for r in williams_square(len(config.settings))]
    by_robots, by_settings = Counter(m[1] for m in people), Counter(m[2] for m in people)
    return {k: by_robots[k] for k in robots}, {k: by_settings[k] for k in settings}


@pytest.mark.parametrize("robots", [2, 3])
def test_within_subject_robot_and_setting_orders_balance_over_24_completers_despite_dropouts(
    db_url, robots
):
    config = within_config(robots)
    clock = ManualClock()
    with LiveServer(db_url, clock=clock) as live:
        _make(db_url, config)
        held, completers = within_run(live, config, clock)
    # Before the time-out, the 12 places held (9 completers and the 3 who left) are balanced
    # in both factors already: the first robot is not everyone's first.
    assert len(held) == 12
    for counts in _orders(config, held):
        assert _spread(list(counts.values())) <= 1, counts
    assert len(completers) == 24
    by_robots, by_settings = _orders(config, completers)
    assert sum(by_robots.values()) == sum(by_settings.values()) == 24  # every order is listed
    assert _spread(list(by_robots.values())) <= 1, by_robots
    assert _spread(list(by_settings.values())) <= 1, by_settings
    assert all(condition == order[0] for _, order, _, condition in completers)
    firsts = Counter(condition for *_, condition in completers)
    assert sorted(firsts) == sorted(config.within or ())
    assert _spread(list(firsts.values())) <= 1, firsts


def test_a_within_subject_quota_counts_people_and_closes_when_they_have_met_every_robot(db_url):
    config = within_config(
        2, name="wquota", settings=["highway"], target_per_condition=2, full={"code": "FULL-W"}
    )
    with LiveServer(db_url) as live, httpx.Client(base_url=live.url, timeout=60) as http:
        _make(db_url, config)
        people = [Walker(http, "wquota", PROLIFIC_PID=f"w{i}") for i in range(3)]
        for w in people[:2]:
            w.qualify()
        people[2].qualify()  # two people hold the places: each meets both robots
        assert people[2].step == {"kind": "done", "outcome": "full"}
        assert people[2].state["content"]["code"] == "FULL-W"
        for w in people[:2]:
            w.finish()
        r = http.post("/api/studies/wquota/start", json={"params": {"PROLIFIC_PID": "w3"}})
        assert r.status_code == 403 and r.json()["exit"]["code"] == "FULL-W"
    engine = make_engine(db_url)
    with reader_factory(engine)() as s:
        assert s.scalar(select(Study.state).where(Study.name == "wquota")) == "closed"
    engine.dispose()
    completers = [m for m in met(db_url, "wquota") if m[0] == "completed"]
    assert sorted(m[1] for m in completers) == [("noise", "stack"), ("stack", "noise")]
