"""Every exit in real Chromium: declined, screened out, completed (with its redirect), a
closed or paused study's link, and a full study, each with the study's own code."""

from __future__ import annotations

from playwright.sync_api import expect
from sqlalchemy import func, select

from server.store.db import make_engine, session_factory, transaction
from server.store.models import Participant
from server.store.studies import set_state
from server.study.config import StudyConfig
from tests.participant_page import WAIT, ParticipantPage
from tests.studies import create_open_study

EXITS = {
    "completed": {"code": "C0FFEE"},
    "screened_out": {"code": "SCR33N"},
    "declined": {"code": "N0C0NS"},
    "full": {"code": "FU11"},
}


def _make(url: str, state: str | None = None, **kw) -> None:
    engine = make_engine(url)
    with transaction(session_factory(engine)) as s:
        create_open_study(s, StudyConfig(**{**EXITS, **kw}))
        if state:
            set_state(s, kw["name"], state)
    engine.dispose()


def _statuses(url: str) -> list[str]:
    engine = make_engine(url)
    with session_factory(engine)() as s:
        out = list(s.scalars(select(Participant.status).order_by(Participant.arrival)))
    engine.dispose()
    return out


def test_declining_consent_shows_the_declined_code(site, new_page, shots):
    _make(site.db_url, name="exits")
    me = ParticipantPage(new_page(), site.url)
    me.open("exits", "?PROLIFIC_PID=dec&SESSION_ID=s1")
    me.button("I do not agree").click()
    expect(me.page.locator("#done-heading")).to_have_text("You chose not to take part")
    expect(me.page.locator("#done-code-value")).to_have_text("N0C0NS")
    me.shot(shots, "declined")
    assert _statuses(site.db_url) == ["withdrawn"]


def test_failing_the_questions_shows_the_screened_out_code(site, new_page, shots):
    _make(site.db_url, name="exits")
    me = ParticipantPage(new_page(), site.url)
    me.open("exits")
    me.consent_and_read()
    wrong = StudyConfig(name="x").questions[0].options[-1]
    me.answer(wrong)
    expect(me.page.locator("#question-feedback")).to_contain_text("1 try left", timeout=WAIT)
    me.answer(wrong)
    expect(me.page.locator("#done-code-value")).to_have_text("SCR33N", timeout=WAIT)
    expect(me.page.locator("#done-heading")).to_have_text("Thank you for your interest")
    me.shot(shots, "screened-out")


def test_completing_shows_the_completion_code_and_goes_to_the_redirect(site, new_page, shots):
    back = f"{site.url}/static/css/study.css?cc=C0FFEE"  # a page of ours stands in for Prolific
    _make(
        site.db_url,
        name="exits",
        trials_per_setting=1,
        settings=["highway"],
        completed={"code": "C0FFEE", "redirect_url": back},
    )
    page = new_page()
    me = ParticipantPage(page, site.url)
    me.open("exits")
    me.consent_and_read()
    me.answer_questions()
    me.watch_clip(1, of=1)
    me.choose("pass")
    me.watch_outcome()
    me.next()
    expect(page.locator("#done-code-value")).to_have_text("C0FFEE", timeout=WAIT)
    expect(page.get_by_role("link", name="Continue now")).to_have_attribute("href", back)
    me.shot(shots, "completed")
    page.clock.run_for(4_500)
    page.wait_for_url(back, timeout=WAIT)


def test_a_closed_study_link_shows_the_full_exit_and_creates_nobody(site, new_page, shots):
    _make(site.db_url, name="shut", state="closed")
    page = new_page()
    page.goto(f"{site.url}/s/shut?PROLIFIC_PID=late")
    expect(page.get_by_role("heading", name="This study has closed")).to_be_visible()
    expect(page.locator("#exit-code")).to_have_text("FU11")
    page.screenshot(path=str(shots / "closed.png"), full_page=True)
    assert _statuses(site.db_url) == []


def test_a_paused_study_link_says_to_come_back_later(site, new_page, shots):
    _make(site.db_url, name="wait", state="paused")
    page = new_page(width=390, height=800)  # a phone
    page.goto(f"{site.url}/s/wait")
    expect(page.get_by_role("heading", name="This study is paused")).to_be_visible()
    expect(page.locator("#unavailable-text")).to_contain_text("try again later")
    expect(page.locator("#exit-code")).to_have_count(0)
    page.screenshot(path=str(shots / "paused.png"), full_page=True)


def test_a_study_that_fills_while_someone_reads_gives_them_the_full_exit(site, new_page, shots):
    _make(site.db_url, name="tiny", target_per_condition=1, settings=["highway"])
    first, second = (ParticipantPage(new_page(), site.url) for _ in range(2))
    first.open("tiny", "?PROLIFIC_PID=first")
    second.open("tiny", "?PROLIFIC_PID=second")
    first.consent_and_read()
    first.answer_questions()  # takes the only place
    expect(first.page.locator("#trial")).to_be_visible(timeout=WAIT)
    second.consent_and_read()
    second.answer_questions()
    expect(second.page.locator("#done-heading")).to_have_text("This study is full", timeout=WAIT)
    expect(second.page.locator("#done-code-value")).to_have_text("FU11")
    second.shot(shots, "full-after-questions")
    # A later arrival is told at the link, and nobody is stored for them.
    late = new_page()
    late.goto(f"{site.url}/s/tiny?PROLIFIC_PID=third")
    expect(late.get_by_role("heading", name="This study is full")).to_be_visible()
    expect(late.locator("#exit-code")).to_have_text("FU11")
    late.screenshot(path=str(shots / "full-at-the-link.png"), full_page=True)
    assert _statuses(site.db_url) == ["in-progress", "full"]
    engine = make_engine(site.db_url)
    with session_factory(engine)() as s:
        assert s.scalar(select(func.count()).select_from(Participant)) == 2
    engine.dispose()


def test_a_study_link_opened_in_a_background_tab_starts_nobody_until_it_is_shown(site, new_page):
    _make(site.db_url, name="later")
    page = new_page()
    # As a prerendered page or a background tab: hidden until the test shows it.
    page.add_init_script(
        """window.__hidden = true;
        Object.defineProperty(document, "visibilityState",
            {configurable: true, get: () => (window.__hidden ? "hidden" : "visible")});"""
    )
    page.goto(f"{site.url}/s/later?PROLIFIC_PID=bg")
    expect(page.get_by_role("heading", name="Starting the study…")).to_be_visible()
    page.wait_for_load_state("networkidle")
    assert _statuses(site.db_url) == []
    page.evaluate("window.__hidden = false; document.dispatchEvent(new Event('visibilitychange'))")
    expect(page.get_by_role("button", name="I agree to take part")).to_be_visible(timeout=WAIT)
    assert _statuses(site.db_url) == ["started"]
