"""Stimulus quality in real Chromium: the requirements check before consent, and a clip
that pauses while its tab is hidden, with what the page measured stored per trial."""

from __future__ import annotations

import pytest
from playwright.sync_api import expect
from sqlalchemy import select

from server.store.db import make_engine, reader_factory, session_factory, transaction
from server.store.models import Event, Trial
from server.study.config import StudyConfig
from tests.participant_page import CLIP_MS, FRAME_MS, WAIT, ParticipantPage
from tests.studies import create_open_study

REQUIREMENTS = {"min_width": 800, "min_height": 600, "min_fps": 30, "probe_ms": 500}


def _make(url: str, **kw) -> None:
    engine = make_engine(url)
    with transaction(session_factory(engine)) as s:
        create_open_study(s, StudyConfig(**kw))
    engine.dispose()


def _rows(url: str, model, *where):  # type: ignore[no-untyped-def]
    engine = make_engine(url)
    with reader_factory(engine)() as s:
        out = list(s.scalars(select(model).where(*where)))
        s.expunge_all()
    engine.dispose()
    return out


def _open_checked(page, url: str) -> None:  # type: ignore[no-untyped-def]
    page.clock.install(time=0)
    page.goto(url)
    page.clock.pause_at(60_000)
    expect(page.get_by_role("heading", name="Checking your browser")).to_be_visible(timeout=WAIT)
    page.clock.run_for(REQUIREMENTS["probe_ms"] + 100)  # the frame-rate probe


def test_the_requirements_check_tells_a_small_viewport_what_to_change_and_passes_a_big_one(
    site, new_page, shots
):
    _make(site.db_url, name="req", requirements=REQUIREMENTS, unsupported={"code": "N0SUP"})
    page = new_page(width=390, height=700)  # a phone: narrower than the study needs
    _open_checked(page, f"{site.url}/s/req?PROLIFIC_PID=small")
    expect(page.locator("#check-fixes")).to_contain_text(
        "Make the window at least 800\u00d7600 pixels (it is 390\u00d7700 now)", timeout=WAIT
    )
    expect(page.locator("#done")).to_be_hidden()  # no exit: they may fix it, or choose to leave
    assert "N0SUP" not in page.content()
    page.screenshot(path=str(shots / "told.png"), full_page=True)
    # Only whether it passed is stored before consent, none of the measurements.
    (event,) = _rows(site.db_url, Event, Event.kind == "requirements")
    assert event.data == {"passed": False, "unmet": ["window"]}
    big = new_page(width=1100, height=900)
    _open_checked(big, f"{site.url}/s/req?PROLIFIC_PID=big")
    expect(big.get_by_role("button", name="I agree to take part")).to_be_visible(timeout=WAIT)


def _set_hidden(page, hidden: bool) -> None:  # type: ignore[no-untyped-def]
    # As a browser does when the participant switches tabs: visibility, then the event.
    page.evaluate(
        """(hidden) => {
            Object.defineProperty(document, "hidden", {configurable: true, get: () => hidden});
            Object.defineProperty(document, "visibilityState",
                {configurable: true, get: () => (hidden ? "hidden" : "visible")});
            document.dispatchEvent(new Event("visibilitychange"));
        }""",
        hidden,
    )


def test_a_hidden_tab_pauses_the_clip_and_the_trial_records_how_it_was_seen(site, new_page, shots):
    _make(site.db_url, name="seen", settings=["highway"], trials_per_setting=1)
    page = new_page(width=1100, height=900)
    me = ParticipantPage(page, site.url)
    me.open("seen")
    me.consent_and_read()
    me.answer_questions()
    expect(page.locator("#trial-status")).to_have_text("Watch the start of the interaction.")
    canvas = page.locator("#clip")
    page.clock.run_for(1_000)
    _set_hidden(page, True)
    page.evaluate("window.dispatchEvent(new Event('blur'))")
    paused = canvas.screenshot()
    page.clock.run_for(5_000)  # longer than the whole clip: it stands still meanwhile
    assert canvas.screenshot() == paused, "the clip played on in a hidden tab"
    expect(page.locator("#choices")).to_be_hidden()
    me.shot(shots, "hidden")
    _set_hidden(page, False)
    page.clock.run_for(CLIP_MS - 1_000 - 250)  # the rest of the clip, less a little
    assert canvas.screenshot() != paused, "the clip did not go on once the tab was shown"
    expect(page.locator("#choices")).to_be_hidden()
    for _ in range(100):
        if page.locator("#choices").is_visible():
            break
        page.clock.run_for(FRAME_MS)
    expect(page.locator("#choices")).to_be_visible()
    page.get_by_role("button", name="Replay the clip").click()
    page.clock.run_for(CLIP_MS + 100)
    me.choose("yield")
    (trial,) = _rows(site.db_url, Trial)
    assert trial.hidden_ms == pytest.approx(5_000, abs=FRAME_MS)
    assert (trial.blur_events, trial.replays) == (1, 1)
    assert (trial.viewport_w, trial.viewport_h, trial.device_pixel_ratio) == (1100, 900, 1)
    assert trial.frame_median_ms == pytest.approx(FRAME_MS, abs=1)
    assert trial.frame_max_ms <= FRAME_MS + 1 and trial.dropped_frames == 0
