"""The participant API over real HTTP, on SQLite and PostgreSQL."""

from __future__ import annotations

import itertools
from concurrent.futures import ThreadPoolExecutor

import httpx
import pytest
from sqlalchemy import func, select

from server.clock import ManualClock
from server.sim import scenarios
from server.store.db import make_engine, session_factory, transaction
from server.store.models import Event, Participant, QuestionResponse, Study, Trial
from server.study.config import ConditionConfig, StudyConfig
from server.study.trial import TrialSpec, digest, frames, run_clip, run_outcome
from tests.conftest import LiveServer
from tests.participant_client import Walker, rid
from tests.studies import create_open_study


def _sessions(url: str):
    return session_factory(make_engine(url))


def _make_study(url: str, **kw) -> None:
    config = StudyConfig(**kw)
    with transaction(_sessions(url)) as s:
        create_open_study(s, config)


def _count(url: str, model, *where) -> int:
    with _sessions(url)() as s:
        return s.scalar(select(func.count()).select_from(model).where(*where))


def test_a_participant_completes_all_36_trials_of_the_demo(http, live):
    w = Walker(http, "demo", PROLIFIC_PID="p-full")
    assert w.step == {"kind": "consent"}
    w.qualify()
    assert w.step == {"kind": "trial", "index": 0, "phase": "clip"}
    w.finish()
    assert w.step == {"kind": "done", "outcome": "completed"}
    assert w.state["status"] == "completed" and w.state["content"]["code"] == "COMPLETE"
    assert len(w.outcomes) == 36
    with _sessions(live.db_url)() as s:
        trials = s.scalars(select(Trial).order_by(Trial.index)).all()
        assert [t.index for t in trials] == list(range(36))
        assert {t.setting for t in trials} == {"highway", "intersection", "roundabout"}
        for setting in ("highway", "intersection", "roundabout"):
            assert sorted(t.interaction for t in trials if t.setting == setting) == list(
                range(1, 13)
            )
        running = 0.0
        for t, out in zip(trials, w.outcomes, strict=True):
            running = round(running + t.points, 1)
            assert t.running_score == out["running_score"] == pytest.approx(running)
            assert t.reaction_ms == 850 and t.choice == "pass"
        # The planner memory carries from each interaction to the next in its setting.
        last = {}
        for t in trials:
            key = (t.condition, t.setting)
            assert t.memory_before == last.get(key, {})
            last[key] = t.memory_after
        p = s.scalar(select(Participant))
        assert p.score == pytest.approx(running)


def test_concurrent_qualifiers_are_balanced_across_conditions(http, live):
    conditions = [ConditionConfig(name=f"c{i}") for i in range(4)]
    _make_study(live.db_url, name="four", conditions=conditions, trials_per_setting=1)

    def start(i: int) -> str:
        with httpx.Client(base_url=live.url, timeout=60) as c:
            w = Walker(c, "four", PROLIFIC_PID=f"x{i}")
            w.qualify()
            return w.state["status"]

    with ThreadPoolExecutor(max_workers=24) as pool:
        statuses = list(pool.map(start, range(120)))
    assert statuses == ["in-progress"] * 120
    with _sessions(live.db_url)() as s:
        rows = s.execute(
            select(Participant.condition_id, func.count()).group_by(Participant.condition_id)
        ).all()
        assert sorted(n for _, n in rows) == [30, 30, 30, 30]
        arrivals = sorted(s.scalars(select(Participant.arrival)).all())
        assert arrivals == list(range(120))


def test_an_arrival_gets_its_condition_only_when_it_passes_the_questions(http, live):
    conditions = [ConditionConfig(name="c1"), ConditionConfig(name="c2")]
    _make_study(live.db_url, name="later", conditions=conditions)
    w = Walker(http, "later", PROLIFIC_PID="w")
    w.consent()
    w.instructions()
    with _sessions(live.db_url)() as s:
        p = s.scalar(select(Participant))
        assert (p.condition_id, p.latin_row, p.schedule) == (None, None, [])
    w.answer()
    w.answer()
    assert w.step == {"kind": "trial", "index": 0, "phase": "clip"}
    with _sessions(live.db_url)() as s:
        p = s.scalar(select(Participant))
        assert (p.condition.name, p.latin_row, len(p.schedule)) == ("c1", 0, 36)


def test_a_dropouts_slot_and_row_are_reissued_after_the_timeout(db_url):
    clock = ManualClock()
    with LiveServer(db_url, clock=clock) as live, httpx.Client(base_url=live.url) as http:
        conditions = [ConditionConfig(name="c1"), ConditionConfig(name="c2")]
        _make_study(live.db_url, name="drop", conditions=conditions, timeout_minutes=30)
        a, b = (Walker(http, "drop", PROLIFIC_PID=n) for n in "ab")
        a.qualify()  # c1, row 0
        b.qualify()  # c2, row 0
        clock.advance(29 * 60)  # b comes back within the timeout ...
        b.trial()
        clock.advance(2 * 60)  # ... a (c1) has been quiet for 31 minutes
        c = Walker(http, "drop", PROLIFIC_PID="c")
        c.qualify()
        with _sessions(live.db_url)() as s:
            by_ext = {p.external_id: p for p in s.scalars(select(Participant)).all()}
            held = {k: (p.condition.name, p.latin_row) for k, p in by_ext.items()}
            assert by_ext["prolific:a"].status == "timed-out"
            # a's slot and row went back to the pool, and c got them.
            assert held == {
                "prolific:a": ("c1", 0),
                "prolific:b": ("c2", 0),
                "prolific:c": ("c1", 0),
            }
            timed_out = select(func.count()).select_from(Event).where(Event.kind == "timed-out")
            assert s.scalar(timed_out) == 1
        # a comes back to the trial it left: active again, with the schedule it had.
        back = Walker(http, "drop", PROLIFIC_PID="a")
        assert back.token == a.token and back.state["status"] == "in-progress"


def test_trial_order_is_balanced_over_a_full_latin_square_cycle(http, live):
    _make_study(live.db_url, name="order", trials_per_setting=4)
    for i in range(6):  # three settings: a Williams square of six rows
        Walker(http, "order", PROLIFIC_PID=f"o{i}").qualify()
    with _sessions(live.db_url)() as s:
        people = s.scalars(select(Participant).order_by(Participant.arrival)).all()
        schedules = [p.schedule for p in people]
        assert sorted(p.latin_row for p in people) == list(range(6))
    for position in range(12):
        settings = [sch[position]["setting"] for sch in schedules]
        assert sorted(settings) == sorted(["highway", "intersection", "roundabout"] * 2)
    # Every setting follows every other equally often (first-order carry-over balance).
    pairs = {}
    for sch in schedules:
        for block in range(4):
            seq = [t["setting"] for t in sch[3 * block : 3 * block + 3]]
            for x, y in itertools.pairwise(seq):
                pairs[(x, y)] = pairs.get((x, y), 0) + 1
    assert len(set(pairs.values())) == 1 and len(pairs) == 6


def test_a_repeated_choice_returns_the_same_outcome_and_stores_one_row(http, live):
    _make_study(live.db_url, name="dup", trials_per_setting=1)
    w = Walker(http, "dup", PROLIFIC_PID="dup")
    w.qualify()
    clip = http.get(f"/api/p/{w.token}/trial").json()
    body = {"request_id": rid(), "trial": clip["trial"], "choice": "yield", "reaction_ms": 700}
    first = w.post("choice", body).json()
    again = w.post("choice", body).json()
    # Even after the participant has moved on, the same request id answers the same.
    w.post("next", {"request_id": rid()})
    later = w.post("choice", body).json()
    assert first == again == later
    assert _count(live.db_url, Trial) == 1
    other = w.post("choice", {**body, "request_id": rid()})
    assert other.status_code == 409 and "not the current step" in other.json()["detail"]
    assert _count(live.db_url, Trial) == 1


def test_screened_out_after_failing_the_qualifying_questions(http, live):
    w = Walker(http, "demo", PROLIFIC_PID="fails")
    w.consent()
    w.instructions()
    assert w.answer(correct=False) is False
    assert w.step["kind"] == "question" and w.step["attempts_left"] == 1
    assert w.answer(correct=False) is False
    assert w.step == {"kind": "done", "outcome": "screened-out"}
    assert w.state["status"] == "screened-out" and w.state["content"]["code"] == "SCREENED"
    assert _count(live.db_url, QuestionResponse) == 2
    assert http.get(f"/api/p/{w.token}/trial").status_code == 409


def test_resuming_by_recruitment_id_needs_the_session_id_it_started_with(http, live):
    a = Walker(http, "demo", PROLIFIC_PID="again", STUDY_ID="s1", SESSION_ID="x")
    a.qualify()
    a.trial()
    b = Walker(http, "demo", PROLIFIC_PID="again", STUDY_ID="s1", SESSION_ID="x")
    assert b.token == a.token and b.step == a.step == {"kind": "trial", "index": 1, "phase": "clip"}
    # Whoever else knows the Prolific id (another session id, or none) takes over nothing.
    for params in ({"PROLIFIC_PID": "again", "SESSION_ID": "y"}, {"PROLIFIC_PID": "again"}):
        r = http.post("/api/studies/demo/start", json={"params": params})
        assert r.status_code == 409 and "already started from another link" in r.json()["detail"]
        assert a.token not in r.text
    # Where the recruiter sends no session id, the recruitment id alone resumes; an MTurk
    # worker id is not a recruitment id here (MTurk is not supported): a new arrival.
    n = Walker(http, "demo", workerId="W2")
    assert Walker(http, "demo", workerId="W2").token != n.token
    assert _count(live.db_url, Participant) == 3
    # Opening the link stores nothing: its page resumes with the same POST.
    again = {"PROLIFIC_PID": "again", "STUDY_ID": "s1", "SESSION_ID": "x"}
    r = http.get("/s/demo", params=again, follow_redirects=False)
    assert r.status_code == 200 and "/static/js/start.js" in r.text and a.token not in r.text
    assert _count(live.db_url, Participant) == 3
    with _sessions(live.db_url)() as s:
        p = s.scalar(select(Participant).where(Participant.token == a.token))
        assert p.external == again and p.step.model_dump() == a.step


def test_resume_at_every_step_and_across_a_server_restart(db_url):
    # Two identical studies (same seed): one participant runs straight through, the other
    # stops, the server is replaced by a new instance on the same database, and it resumes.
    with LiveServer(db_url) as srv:
        _make_study(db_url, name="straight", trials_per_setting=2, seed=7)
        _make_study(db_url, name="restart", trials_per_setting=2, seed=7)
        with httpx.Client(base_url=srv.url, timeout=60) as http:
            straight = Walker(http, "straight")
            straight.qualify()
            straight.finish()
            w = Walker(http, "restart")
            token = w.token
            for action in (w.consent, w.instructions, w.answer, w.answer):
                before = w.step
                assert w.refresh()["step"] == before  # a reload shows the same step
                action()
            for _ in range(3):
                w.trial()
                assert w.refresh()["step"] == w.step
            # Between a choice and "next" the page shows the outcome, after a reload too.
            k = http.get(f"/api/p/{token}/trial").json()["trial"]
            body = {"request_id": rid(), "trial": k, "choice": "pass", "reaction_ms": 850}
            w.outcomes.append(w.post("choice", body).json())
            assert w.refresh()["step"] == {"kind": "trial", "index": k, "phase": "outcome"}
            w.state = w.post("next", {"request_id": rid()}).json()
            clip_before = http.get(f"/api/p/{token}/trial").json()
    with LiveServer(db_url) as srv2, httpx.Client(base_url=srv2.url, timeout=60) as http:
        w.http = http
        assert w.refresh()["step"] == {"kind": "trial", "index": 4, "phase": "clip"}
        assert http.get(f"/api/p/{token}/trial").json() == clip_before
        w.finish()
    assert [o["frames"] for o in w.outcomes] == [o["frames"] for o in straight.outcomes]
    assert [o["points"] for o in w.outcomes] == [o["points"] for o in straight.outcomes]
    with _sessions(db_url)() as s:
        rows = {
            name: s.scalars(
                select(Trial)
                .join(Participant)
                .join(Study)
                .where(Study.name == name)
                .order_by(Trial.index)
            ).all()
            for name in ("straight", "restart")
        }
        assert [t.memory_after for t in rows["restart"]] == [
            t.memory_after for t in rows["straight"]
        ]
        # And each stored trial re-simulates from its seed and memory to the same frames.
        t = rows["restart"][5]
        cond = t.condition
        spec = TrialSpec(t.setting, "stackelberg", {}, t.seed, t.memory_before or None)
        out = run_outcome(spec, run_clip(spec), t.choice)
        assert digest(frames(scenarios.get(t.setting), out.states)) == t.outcome_hash
        assert cond == "stackelberg"


def _snapshot(url: str) -> tuple[int, ...]:
    return tuple(_count(url, m) for m in (Participant, Trial, QuestionResponse, Event))


def test_bad_input_gets_a_clear_4xx_and_writes_nothing(http, live):
    w = Walker(http, "demo", PROLIFIC_PID="bad")
    before = _snapshot(live.db_url)
    cases = [
        (http.post("/api/studies/nope/start", json={"params": {}}), 404, "no study named 'nope'"),
        (http.get("/api/p/not-a-token"), 404, "unknown participant link"),
        (w.post("consent", {"request_id": rid()}), 422, "agree"),
        (w.post("consent", {"request_id": "short", "agree": True}), 422, "request_id"),
        (http.post(f"/api/p/{w.token}/consent", content=b"{not json"), 422, ""),
        (
            w.post(
                "choice", {"request_id": rid(), "trial": 0, "choice": "swerve", "reaction_ms": 5}
            ),
            422,
            "choice",
        ),
        (
            w.post("choice", {"request_id": rid(), "trial": 0, "choice": "pass", "reaction_ms": 5}),
            409,
            "not the current step",
        ),
        (
            w.post("answer", {"request_id": rid(), "question": "points", "answer": "x"}),
            409,
            "not the current step",
        ),
        (w.post("next", {"request_id": rid()}), 409, "not the current step"),
        (http.get(f"/api/p/{w.token}/trial"), 409, "not the current step"),
        (http.get(f"/api/p/{w.token}/outcome"), 409, "not the current step"),
        (http.get("/api/scenarios/motorway"), 404, "unknown setting 'motorway'"),
        (http.get("/api/admin/options"), 401, ""),
    ]
    for response, status, words in cases:
        assert response.status_code == status, response.text
        assert words in response.json()["detail"]
    assert _snapshot(live.db_url) == before
    w.consent()
    w.instructions()
    wrong_q = w.post("answer", {"request_id": rid(), "question": "your-car", "answer": "Both cars"})
    assert wrong_q.status_code == 409 and "current question is 'points'" in wrong_q.json()["detail"]
    not_option = w.post("answer", {"request_id": rid(), "question": "points", "answer": "money"})
    assert (
        not_option.status_code == 422
        and "one of the question's options" in not_option.json()["detail"]
    )
    assert _count(live.db_url, QuestionResponse) == 0


def test_the_pages_and_their_files_are_served_with_the_security_policy(http):
    for path in ("/", "/admin", "/p/any-token"):
        r = http.get(path)
        assert r.status_code == 200 and r.headers["content-type"].startswith("text/html")
        assert "script-src 'self'" in r.headers["content-security-policy"]
    module = http.get("/static/js/participant.js")
    assert module.status_code == 200 and "javascript" in module.headers["content-type"]
    assert module.headers["cache-control"] == "no-cache"
    assert http.get("/static/js/nothing.js").status_code == 404
    scene = http.get("/api/scenarios/highway").json()
    assert scene["scenario"]["name"] == "highway" and len(scene["still"]) == 2
