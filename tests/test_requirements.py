"""The requirements check over real HTTP, on SQLite and PostgreSQL: a failed check says what
to change, keeps the participant at the check and stores only whether it passed; the
`unsupported` exit comes only when the participant chooses to leave."""

from __future__ import annotations

import json

from sqlalchemy import select

from server.store import participants as ops
from server.store.db import make_engine, session_factory, transaction
from server.store.models import Event, Participant, QuestionResponse, Trial
from server.study.config import StudyConfig
from server.study.steps import CheckStep
from tests.participant_client import Walker, rid
from tests.studies import create_open_study

REQUIREMENTS = {"min_width": 800, "min_height": 600, "min_fps": 30, "probe_ms": 500}
UNSUPPORTED = {
    "code": "N0SUP",
    "redirect_url": "https://app.prolific.com/submissions/complete?cc=N0SUP",
}
SMALL = {"width": 600, "height": 500, "pointer": "fine", "keyboard": True, "fps": 60.0}
BIG = {**SMALL, "width": 1000, "height": 700}


def _make(url: str, **kw) -> None:
    engine = make_engine(url)
    with transaction(session_factory(engine)) as s:
        create_open_study(s, StudyConfig(**kw))
    engine.dispose()


def _stored(url: str, token: str) -> tuple[Participant, list[Event], int]:
    """The participant, their events, and how many answers and trials they have."""
    engine = make_engine(url)
    with session_factory(engine)() as s:
        p = s.scalar(select(Participant).where(Participant.token == token))
        events = list(
            s.scalars(select(Event).where(Event.participant_id == p.id).order_by(Event.id))
        )
        rows = sum(
            len(s.scalars(select(m.id).where(m.participant_id == p.id)).all())
            for m in (QuestionResponse, Trial)
        )
        s.expunge_all()
    engine.dispose()
    return p, events, rows


def _check(w: Walker, measured: dict, request_id: str | None = None):  # type: ignore[no-untyped-def]
    return w.post("check", {"request_id": request_id or rid(), **measured})


def test_a_failed_check_says_what_to_change_keeps_the_check_and_stores_only_pass_fail(http, live):
    _make(live.db_url, name="req", requirements=REQUIREMENTS, unsupported=UNSUPPORTED)
    w = Walker(http, "req", PROLIFIC_PID="small", SESSION_ID="s1")
    assert w.step == {"kind": "check"}
    r = _check(w, {**SMALL, "pointer": "coarse", "fps": 24.4}, "failed-check-1")
    assert r.status_code == 200
    state = r.json()
    assert state["step"] == {"kind": "check"} and state["status"] == "started"
    assert state["content"]["unmet"] == ["window", "fps"]
    assert state["content"]["shortfalls"] == [
        "Make the window at least 800\u00d7600 pixels (it is 600\u00d7500 now): enlarge or "
        "maximise it, or zoom out with Ctrl and \u2212 (⌘ and \u2212 on a Mac).",
        "Use a smoother display: it showed 24.4 frames a second and the study needs 30. Close "
        "other tabs and programs, or plug in a laptop, then check again.",
    ]
    assert "code" not in state["content"] and "N0SUP" not in r.text
    # The same request again (the page retried): the same answer, stored once.
    again = _check(w, {**SMALL, "pointer": "coarse", "fps": 24.4}, "failed-check-1")
    assert again.json()["content"]["shortfalls"] == state["content"]["shortfalls"]
    p, events, rows = _stored(live.db_url, w.token)
    assert (p.status, p.step, rows) == ("started", CheckStep(), 0)
    assert [(e.kind, e.data) for e in events] == [
        ("started", {"arrival": 0, "preview": False}),
        ("requirements", {"passed": False, "unmet": ["window", "fps"]}),
    ]
    # Nothing measured anywhere in what is stored of them: only the recruiter's ids.
    stored = json.dumps(
        [p.step.model_dump(), p.external, p.memory, p.schedule, [e.data for e in events]]
    )
    for measured in ("600", "500", "24.4", "coarse", '"width":', '"fps":', '"pointer":'):
        assert measured not in stored, measured
    assert p.external == {"PROLIFIC_PID": "small", "SESSION_ID": "s1"}
    # Still at the requirements step: consent is not the step yet.
    assert w.post("consent", {"request_id": rid(), "agree": True}).status_code == 409
    # Fixed, checked again: on to consent, and the log says it passed.
    fixed = _check(w, BIG)
    assert fixed.json()["step"] == {"kind": "consent"} and "unmet" not in fixed.json()["content"]
    _, events, _ = _stored(live.db_url, w.token)
    assert [e.data for e in events if e.kind == "requirements"] == [
        {"passed": False, "unmet": ["window", "fps"]},
        {"passed": True},
    ]


def test_returning_with_a_larger_window_resumes_at_the_check_and_passes(http, live):
    _make(live.db_url, name="req", requirements=REQUIREMENTS, unsupported=UNSUPPORTED)
    first = Walker(http, "req", PROLIFIC_PID="back", SESSION_ID="s1")
    assert _check(first, SMALL).json()["step"] == {"kind": "check"}
    later = Walker(http, "req", PROLIFIC_PID="back", SESSION_ID="s1")  # the link again
    assert later.token == first.token and later.step == {"kind": "check"}
    assert "code" not in later.state["content"]
    assert _check(later, BIG).json()["step"] == {"kind": "consent"}
    later.qualify()
    assert later.step["kind"] == "trial"


def test_leaving_at_the_check_gives_the_unsupported_exit_and_nothing_else_does(http, live):
    _make(live.db_url, name="req", requirements=REQUIREMENTS, unsupported=UNSUPPORTED)
    w = Walker(http, "req", PROLIFIC_PID="leaves", SESSION_ID="s1")
    for _ in range(3):  # failing again and again never ends their part
        assert _check(w, SMALL).json()["step"] == {"kind": "check"}
    r = w.post("leave", {"request_id": "leave-once"})
    assert r.status_code == 200
    state = r.json()
    assert state["status"] == "unsupported"
    assert state["step"] == {
        "kind": "done",
        "outcome": "unsupported",
        "unmet": ["window"],
        "shortfalls": ["a window at least 800\u00d7600 pixels"],
    }
    assert (state["content"]["code"], state["content"]["redirect_url"]) == (
        "N0SUP",
        UNSUPPORTED["redirect_url"],
    )
    assert w.post("leave", {"request_id": "leave-once"}).json() == state  # a retry: the same
    assert w.post("leave", {"request_id": rid()}).status_code == 409  # not at the check now
    assert _check(w, BIG).status_code == 409
    back = Walker(http, "req", PROLIFIC_PID="leaves", SESSION_ID="s1")
    assert back.step["outcome"] == "unsupported"  # leaving is final, as every exit is
    p, events, _ = _stored(live.db_url, w.token)
    assert p.status == "unsupported"
    assert [(e.kind, e.data) for e in events][-1] == ("unsupported", {"unmet": ["window"]})


def test_leave_is_only_at_the_check_and_without_a_failed_check_names_every_requirement(http, live):
    _make(live.db_url, name="req", requirements=REQUIREMENTS, unsupported=UNSUPPORTED)
    _make(live.db_url, name="open")  # no requirements: no check step
    plain = Walker(http, "open")
    assert plain.post("leave", {"request_id": rid()}).status_code == 409
    w = Walker(http, "req")
    state = w.post("leave", {"request_id": rid()}).json()
    assert state["step"]["shortfalls"] == [
        "a window at least 800\u00d7600 pixels",
        "a keyboard, a mouse or a touch screen",
        "a display that shows at least 30 frames a second",
    ]


def test_a_studys_own_fix_words_fill_their_places_and_leave_unknown_ones_as_written():
    config = StudyConfig(
        name="de",
        requirements=REQUIREMENTS,
        texts={"fix_window": "Fenster {width}x{height}, mindestens {min_width} {oops} {"},
    )
    measured = {**SMALL, "fps": 60.0}
    assert ops.shortfalls(config, measured) == ["Fenster 600x500, mindestens 800 {oops} {"]
