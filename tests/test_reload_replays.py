"""A clip sent again before the choice (a reload mid-clip, a second tab) is a replay the
server counts, whatever the page reports: over HTTP on SQLite and PostgreSQL, and a real
reload in Chromium."""

from __future__ import annotations

from playwright.sync_api import expect
from sqlalchemy import select

from server.store.db import make_engine, reader_factory, session_factory, transaction
from server.store.models import Event, Participant, Trial
from server.study.config import StudyConfig
from tests.participant_client import Walker, rid
from tests.participant_page import WAIT, ParticipantPage
from tests.studies import create_open_study

QUALITY = {
    "frame_median_ms": 16.7, "frame_p95_ms": 18.0, "frame_max_ms": 30.0, "dropped_frames": 0,
    "hidden_ms": 0.0, "blur_events": 0, "replays": 0, "viewport_w": 1280, "viewport_h": 720,
    "device_pixel_ratio": 1.0,
}  # fmt: skip


def _make(url: str, **kw) -> None:
    engine = make_engine(url)
    with transaction(session_factory(engine)) as s:
        create_open_study(s, StudyConfig(**kw))
    engine.dispose()


def _trials(url: str, token: str) -> tuple[list[Trial], list[dict]]:
    """The participant's trials, and the data of their clip-shown events."""
    engine = make_engine(url)
    with reader_factory(engine)() as s:
        p = s.scalar(select(Participant).where(Participant.token == token))
        out = list(
            s.scalars(select(Trial).where(Trial.participant_id == p.id).order_by(Trial.index))
        )
        shown = s.scalars(
            select(Event.data).where(Event.participant_id == p.id, Event.kind == "clip-shown")
        ).all()
        s.expunge_all()
    engine.dispose()
    return out, shown


def _choose(w: Walker, k: int, quality: dict | None) -> None:
    body = {"request_id": rid(), "trial": k, "choice": "pass", "reaction_ms": 600}
    r = w.post("choice", {**body, "quality": quality} if quality else body)
    r.raise_for_status()
    w.post("next", {"request_id": rid()}).raise_for_status()


def test_a_clip_sent_again_before_the_choice_counts_as_a_replay(http, live):
    _make(live.db_url, name="again", settings=["highway"], trials_per_setting=4)
    w = Walker(http, "again", PROLIFIC_PID="reloads")
    w.qualify()
    clip = f"/api/p/{w.token}/trial"
    # Trial 0: one page load whose request was retried (the same view), then a reload (a
    # new view), then the page's own replay button once.
    for view in ("load-one-0001", "load-one-0001", "load-two-0002"):
        assert http.get(clip, params={"view": view}).json()["trial"] == 0
    _choose(w, 0, {**QUALITY, "replays": 1})
    # Trial 1: shown once, no replay.
    http.get(clip, params={"view": "load-two-0003"}).raise_for_status()
    _choose(w, 1, QUALITY)
    # Trial 2: a client that says nothing of quality and sends no view id, reloaded twice:
    # each request is a showing.
    for _ in range(3):
        http.get(clip).raise_for_status()
    _choose(w, 2, None)
    # Trial 3: a client without quality, shown once: nothing measured, nothing invented.
    http.get(clip).raise_for_status()
    _choose(w, 3, None)
    trials, shown = _trials(live.db_url, w.token)
    assert [t.replays for t in trials] == [2, 0, 2, None]
    assert sorted(d["trial"] for d in shown) == [0, 0, 1, 2, 2, 2, 3]
    # A view id off its pattern is refused, and logs nothing.
    assert http.get(clip, params={"view": "a:b"}).status_code == 422


def test_a_clip_sent_after_the_choice_is_not_logged(http, live):
    _make(live.db_url, name="after", settings=["highway"], trials_per_setting=1)
    w = Walker(http, "after")
    w.qualify()
    http.get(f"/api/p/{w.token}/trial", params={"view": "first-view"}).raise_for_status()
    body = {"request_id": rid(), "trial": 0, "choice": "yield", "reaction_ms": 600}
    w.post("choice", {**body, "quality": QUALITY}).raise_for_status()
    assert http.get(f"/api/p/{w.token}/trial", params={"view": "late-view"}).status_code == 409
    trials, shown = _trials(live.db_url, w.token)
    assert [t.replays for t in trials] == [0] and shown == [{"trial": 0}]


def test_a_reload_mid_clip_in_the_browser_is_stored_as_a_replay(site, new_page):
    _make(site.db_url, name="reload", settings=["highway"], trials_per_setting=2)
    page = new_page()
    me = ParticipantPage(page, site.url)
    me.open("reload")
    me.consent_and_read()
    me.answer_questions()
    expect(page.locator("#trial-status")).to_have_text(
        "Watch the start of the interaction.", timeout=WAIT
    )
    page.clock.run_for(1_500)  # half the clip
    page.reload()  # the clip starts again from its first frame
    me.watch_clip(1, of=2)
    me.choose("pass")
    me.watch_outcome()
    me.next()
    me.watch_clip(2, of=2)
    me.choose("yield")
    trials, _ = _trials(site.db_url, me.token)
    assert [t.replays for t in trials] == [1, 0]
    assert page.errors == []
    expect(page.locator("#outcome")).to_be_visible(timeout=WAIT)
