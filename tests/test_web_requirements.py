"""The requirements check in real Chromium: a window too small is told what to change and
gets no code; resized, it checks again and goes on; returning with a larger window
passes; leaving is the participant's choice, and only that gives the `unsupported` exit."""

from __future__ import annotations

from pathlib import Path

from playwright.sync_api import expect
from sqlalchemy import select

from server.store.db import make_engine, reader_factory, session_factory, transaction
from server.store.models import Event, Participant
from server.study.config import StudyConfig
from tests.participant_page import FRAME_MS, WAIT
from tests.studies import create_open_study

REQUIREMENTS = {"min_width": 800, "min_height": 600, "min_fps": 30, "probe_ms": 500}


def _make(url: str, **kw) -> None:
    engine = make_engine(url)
    with transaction(session_factory(engine)) as s:
        create_open_study(s, StudyConfig(**{"name": "req", "requirements": REQUIREMENTS, **kw}))
    engine.dispose()


def _stored(url: str) -> tuple[list[tuple[str, dict]], list[tuple[str, dict]]]:
    """(status, step) of every participant, and (kind, data) of their events."""
    engine = make_engine(url)
    with reader_factory(engine)() as s:
        people = [(p.status, p.step.model_dump()) for p in s.scalars(select(Participant))]
        events = [
            (e.kind, e.data)
            for e in s.scalars(
                select(Event).where(Event.participant_id.is_not(None)).order_by(Event.id)
            )
        ]
    engine.dispose()
    return people, events


def _check(page, url: str | None = None) -> None:  # type: ignore[no-untyped-def]
    """Open ``url`` (or stay), and let the check's frame-rate probe run."""
    if url is not None:
        page.clock.install(time=0)
        page.goto(url)
        page.clock.pause_at(60_000)
    expect(page.get_by_role("heading", name="Checking your browser")).to_be_visible(timeout=WAIT)
    page.clock.run_for(REQUIREMENTS["probe_ms"] + 100)


def _shot(page, shots: Path, name: str) -> None:  # type: ignore[no-untyped-def]
    page.screenshot(path=str(shots / f"{name}.png"), full_page=True)


FIX_WINDOW = "Make the window at least 800\u00d7600 pixels (it is {w}\u00d7{h} now)"


def test_a_small_window_is_told_what_to_fix_gets_no_code_and_goes_on_once_resized(
    site, new_page, shots
):
    _make(site.db_url, unsupported={"code": "N0SUP"})
    page = new_page(width=600, height=500)
    _check(page, f"{site.url}/s/req?PROLIFIC_PID=small&SESSION_ID=s1")
    heading = page.get_by_role("heading", name="Your browser needs a change before you start")
    expect(heading).to_be_visible(timeout=WAIT)
    expect(heading).to_be_focused()
    fixes = page.locator("#check-fixes li")
    expect(fixes).to_have_count(1)
    expect(fixes.first).to_contain_text(FIX_WINDOW.format(w=600, h=500))
    expect(page.locator("#check-window")).to_have_text("Your window is now 600\u00d7500 pixels.")
    expect(page.get_by_role("button", name="Check again")).to_be_visible()
    expect(page.get_by_role("button", name="I can't, leave the study")).to_be_visible()
    assert "N0SUP" not in page.content()
    expect(page.locator("#done")).to_be_hidden()
    _shot(page, shots, "check-failed-600x500")
    people, events = _stored(site.db_url)
    assert people == [("started", {"kind": "check"})]
    assert events[-1] == ("requirements", {"passed": False, "unmet": ["window"]})
    # Resized: the page says the size as it changes, then the check runs again and passes.
    page.set_viewport_size({"width": 1000, "height": 700})
    expect(page.locator("#check-window")).to_have_text("Your window is now 1000\u00d7700 pixels.")
    page.get_by_role("button", name="Check again").click()
    _check(page)
    expect(page.get_by_role("button", name="I agree to take part")).to_be_visible(timeout=WAIT)
    people, events = _stored(site.db_url)
    assert people == [("started", {"kind": "consent"})]
    assert [d for k, d in events if k == "requirements"] == [
        {"passed": False, "unmet": ["window"]},
        {"passed": True},
    ]
    assert page.errors == []


def test_the_same_person_returning_with_a_larger_window_passes(site, new_page):
    _make(site.db_url, unsupported={"code": "N0SUP"})
    link = f"{site.url}/s/req?PROLIFIC_PID=back&SESSION_ID=s1"
    small = new_page(width=600, height=500)
    _check(small, link)
    expect(small.locator("#check-fixes li")).to_contain_text(FIX_WINDOW.format(w=600, h=500))
    small.close()
    big = new_page(width=1100, height=900)  # another window (its own storage), the same link
    _check(big, link)
    expect(big.get_by_role("button", name="I agree to take part")).to_be_visible(timeout=WAIT)
    people, _ = _stored(site.db_url)
    assert people == [("started", {"kind": "consent"})]


def test_a_slow_display_is_told_its_frame_rate(site, new_page):
    # Playwright's clock runs animation frames 16 ms apart: 62.5 a second, short of 100.
    _make(site.db_url, name="smooth", requirements={"min_fps": 100, "probe_ms": 500})
    page = new_page()
    _check(page, f"{site.url}/s/smooth")
    fps = f"{1000 / FRAME_MS:.1f}"
    expect(page.locator("#check-fixes li")).to_have_text(
        f"Use a smoother display: it showed {fps} frames a second and the study needs 100. "
        "Close other tabs and programs, or plug in a laptop, then check again.",
        timeout=WAIT,
    )
    expect(page.locator("#check-window")).to_have_text("")  # the window is not the problem


def test_choosing_to_leave_gives_the_unsupported_exit_with_its_code_and_redirect(
    site, new_page, shots
):
    back = f"{site.url}/static/css/study.css?cc=N0SUP"  # a page of ours stands in for Prolific
    _make(site.db_url, unsupported={"code": "N0SUP", "redirect_url": back})
    page = new_page(width=390, height=844, is_mobile=True, has_touch=True)  # a phone
    _check(page, f"{site.url}/s/req?PROLIFIC_PID=phone&SESSION_ID=s1")
    expect(page.locator("#check-fixes li")).to_contain_text(FIX_WINDOW.format(w=390, h=844))
    assert page.evaluate("document.documentElement.scrollWidth") <= 390  # fits the phone
    _shot(page, shots, "check-failed-phone")
    leave = page.get_by_role("button", name="I can't, leave the study")
    leave.focus()
    page.keyboard.press("Enter")
    expect(page.locator("#done-heading")).to_have_text(
        "Your browser cannot show this study", timeout=WAIT
    )
    expect(page.locator("#done-text")).to_have_text(
        "This study needs a window at least 800\u00d7600 pixels, which this browser could not "
        "offer. Thank you for your interest."
    )
    expect(page.locator("#done-code-value")).to_have_text("N0SUP")
    expect(page.get_by_role("link", name="Continue now")).to_have_attribute("href", back)
    _shot(page, shots, "left-phone")
    people, events = _stored(site.db_url)
    assert [status for status, _ in people] == ["unsupported"]
    assert events[-1] == ("unsupported", {"unmet": ["window"]})
    page.clock.run_for(4_500)
    page.wait_for_url(back, timeout=WAIT)
