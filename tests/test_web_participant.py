"""The participant's pages in real Chromium against a real uvicorn and database."""

from __future__ import annotations

import re

import pytest
from playwright.sync_api import Route, expect
from sqlalchemy import func, select

from server.store.db import make_engine, reader_factory, session_factory, transaction
from server.store.models import Event, Participant, Trial
from server.study.config import OutcomeLink, StudyConfig
from server.study.steps import DoneStep
from tests.participant_page import DEMO, FRAME_MS, WAIT, ParticipantPage
from tests.studies import create_open_study


def _stored(db_url: str, token: str) -> tuple[Participant, list[Trial]]:
    engine = make_engine(db_url)
    try:
        with reader_factory(engine)() as s:
            p = s.scalar(select(Participant).where(Participant.token == token))
            trials = s.scalars(
                select(Trial).where(Trial.participant_id == p.id).order_by(Trial.index)
            ).all()
            s.expunge_all()
            return p, list(trials)
    finally:
        engine.dispose()


def _same_origin_only(page, base_url: str) -> None:
    foreign = [u for u in page.requested if not u.startswith((base_url, "data:", "blob:"))]
    assert foreign == [], f"the page made third-party requests: {foreign}"
    assert page.errors == [], page.errors


@pytest.mark.parametrize("keyboard", [False, True], ids=["clicking", "keyboard"])
def test_a_participant_completes_the_whole_demo_clicking_and_a_one_trial_a_setting_demo_by_keys(
    site, new_page, shots, keyboard
):
    # By keyboard, the demo's own pages with one trial a setting: every page and every
    # shortcut is met, without 33 more trials of what the clicking run checks already.
    study, config = "demo", DEMO
    if keyboard:
        study, config = "demo-short", StudyConfig(name="demo-short", trials_per_setting=1)
        engine = make_engine(site.db_url)
        with transaction(session_factory(engine)) as s:
            create_open_study(s, config)
        engine.dispose()
    page = new_page()
    me = ParticipantPage(page, site.url)
    me.open(study)
    me.shot(shots, "1-consent")
    expect(page.locator("#consent-text")).to_contain_text("research study")
    me.consent_and_read(keyboard)
    me.answer_questions(keyboard)
    picks = []
    for k in range(config.trials):
        me.watch_clip(k + 1, of=config.trials)
        if k == 0:
            me.shot(shots, "3-choice")
        choice = "pass" if k % 3 else "yield"
        me.choose(choice, keyboard, think_ms=700 + k)
        picks.append(choice)
        if k == 0:
            page.clock.run_for(2_000)
            me.shot(shots, "4-outcome")
        me.watch_outcome()
        me.next(keyboard)
    expect(page.locator("#done-code-value")).to_have_text("COMPLETE", timeout=WAIT)
    me.shot(shots, "5-debrief")

    p, trials = _stored(site.db_url, me.token)
    assert p.status == "completed" and p.step == DoneStep(outcome="completed")
    assert [t.choice for t in trials] == picks
    # On the fake clock the reaction time is the think time, to within one animation frame.
    late = [t.reaction_ms - (700 + t.index) for t in trials]
    assert all(0 <= d <= FRAME_MS for d in late), late
    assert me.score() == pytest.approx(p.score)
    assert trials[-1].running_score == pytest.approx(p.score)
    _same_origin_only(page, site.url)


def test_the_clip_is_animated_between_simulation_steps(site, new_page, shots):
    """Mid-clip the cars sit between two server frames, drawn at the display's frame rate."""
    page = new_page()
    me = ParticipantPage(page, site.url)
    me.open()
    me.consent_and_read()
    me.answer_questions()
    expect(page.locator("#trial-status")).to_have_text("Watch the start of the interaction.")
    canvas = page.get_by_role("img", name="Animation of the")
    expect(canvas).to_be_visible()
    before = canvas.screenshot()
    page.clock.run_for(1_550)  # 15.5 steps in: halfway between frames 15 and 16
    me.shot(shots, "2-clip")
    assert canvas.screenshot() != before, "the clip did not move"
    page.clock.run_for(2_000)
    expect(page.locator("#choices")).to_be_visible()
    expect(page.get_by_role("button", name="Replay the clip")).to_be_enabled()


def test_a_reload_mid_trial_resumes_at_the_same_step(site, new_page, shots):
    page = new_page()
    me = ParticipantPage(page, site.url)
    me.open()
    me.consent_and_read()
    me.answer_questions()
    me.watch_clip(1)
    me.choose("pass")
    me.watch_outcome()
    me.next()
    me.watch_clip(2)
    page.reload()  # at trial 2's choice: the clip again, nothing stored yet
    me.watch_clip(2)
    me.shot(shots, "after-reload-at-choice")
    me.choose("yield")
    points = page.locator("#outcome-points").inner_text()
    page.reload()  # at trial 2's outcome: the same outcome, and Next
    expect(page.locator("#outcome")).to_be_visible(timeout=WAIT)
    expect(page.locator("#trial-progress")).to_have_text("Trial 2 of 36")
    expect(page.locator("#outcome-points")).to_have_text(points)
    me.shot(shots, "after-reload-at-outcome")
    me.watch_outcome()
    me.next()
    me.watch_clip(3)
    _, trials = _stored(site.db_url, me.token)
    assert [(t.index, t.choice) for t in trials] == [(0, "pass"), (1, "yield")]
    assert me.score() == pytest.approx(trials[-1].running_score)


def test_a_connection_cut_mid_submit_loses_nothing_and_duplicates_nothing(live, new_page, shots):
    """The first choice request never arrives; the second arrives but its answer is lost."""
    page = new_page()
    me = ParticipantPage(page, live.url)
    me.open()
    me.consent_and_read()
    me.answer_questions()
    me.watch_clip(1)
    attempts: list[dict] = []

    def cut(route: Route) -> None:
        attempts.append(route.request.post_data_json)
        if len(attempts) == 1:
            route.abort("internetdisconnected")
        elif len(attempts) == 2:
            route.fetch()  # the server commits the choice ...
            route.abort("connectionreset")  # ... and the browser never hears back
        else:
            route.continue_()

    page.route("**/api/p/*/choice", cut)
    page.locator("#choose-pass").dblclick()  # a double click submits once
    expect(page.locator("#notice")).to_be_visible(timeout=WAIT)
    me.shot(shots, "connection-lost")
    for _ in range(40):  # the page retries with backoff on the fake clock
        if page.locator("#outcome").is_visible():
            break
        page.clock.run_for(1_000)
        page.wait_for_timeout(50)
    expect(page.locator("#outcome")).to_be_visible()
    expect(page.locator("#notice")).to_be_hidden()
    assert len(attempts) == 3
    assert len({a["request_id"] for a in attempts}) == 1, "every retry carries the same request id"

    p, trials = _stored(live.db_url, me.token)
    assert len(trials) == 1 and trials[0].choice == "pass"
    shown = page.locator("#outcome-points").inner_text()
    assert shown.lstrip("+\u2212") == f"{abs(trials[0].points):.1f}"  # the page's sign is U+2212
    assert me.score() == pytest.approx(p.score)
    engine = make_engine(live.db_url)
    with reader_factory(engine)() as s:
        assert s.scalar(select(func.count()).select_from(Trial)) == 1
    engine.dispose()
    page.unroute("**/api/p/*/choice")
    me.watch_outcome()
    me.next()
    me.watch_clip(2)


def test_a_participant_who_fails_the_questions_is_screened_out(site, new_page, shots):
    page = new_page()
    me = ParticipantPage(page, site.url)
    me.open()
    me.consent_and_read()
    first = DEMO.questions[0]
    wrong = next(o for o in first.options if o != first.answer)
    me.answer(wrong)
    expect(page.locator("#question-feedback")).to_contain_text("1 try left", timeout=WAIT)
    me.shot(shots, "feedback")
    me.answer(wrong)
    expect(page.locator("#done-heading")).to_have_text("Thank you for your interest", timeout=WAIT)
    expect(page.locator("#done-code-value")).to_have_text("SCREENED")
    me.shot(shots, "screened-out")
    p, trials = _stored(site.db_url, me.token)
    assert p.status == "screened-out" and trials == []
    engine = make_engine(site.db_url)
    with reader_factory(engine)() as s:
        kinds = s.scalars(select(Event.kind).where(Event.participant_id == p.id)).all()
    engine.dispose()
    assert "screened-out" in kinds


def test_phone_width_fits_and_everything_has_an_accessible_name(site, new_page, shots):
    page = new_page(width=390, height=844, is_mobile=True, has_touch=True)
    me = ParticipantPage(page, site.url)
    me.open()
    me.consent_and_read()
    me.shot(shots, "phone-instructions")
    me.answer_questions()
    me.watch_clip(1)
    me.shot(shots, "phone-choice")
    overflow = page.evaluate("() => document.documentElement.scrollWidth - window.innerWidth")
    assert overflow <= 0, f"the page is {overflow}px wider than a phone"
    for choice in ("yield", "pass"):
        box = page.locator(f"#choose-{choice}").bounding_box()
        assert box["x"] >= 0 and box["x"] + box["width"] <= 390 and box["height"] >= 44
    # Every button has a name a screen reader can say; the canvas is an image with a label.
    names = page.evaluate(
        """() => [...document.querySelectorAll('button')].filter(b => b.offsetParent)
                 .map(b => (b.getAttribute('aria-label') || b.textContent).trim())"""
    )
    assert names and all(names), names
    expect(page.get_by_role("img", name="Animation of the")).to_be_visible()
    expect(page.get_by_role("group", name="What does your car do?")).to_be_visible()
    page.locator("#choose-yield").tap()
    expect(page.locator("#outcome")).to_be_visible(timeout=WAIT)
    me.shot(shots, "phone-outcome")


def test_the_debrief_redirects_to_the_recruiter_after_the_last_save(site, new_page, shots):
    back = f"{site.url}/healthz?completed=1"
    engine = make_engine(site.db_url)
    with transaction(session_factory(engine)) as s:
        create_open_study(
            s,
            StudyConfig(
                name="redirected",
                settings=["highway"],
                trials_per_setting=1,
                questions=[],
                completed=OutcomeLink(redirect_url=back),
            ),
        )
    engine.dispose()
    page = new_page()
    me = ParticipantPage(page, site.url)
    me.open("redirected")
    me.consent_and_read()
    me.watch_clip(1, of=1)
    me.choose("pass")
    me.watch_outcome()
    me.next()
    expect(page.locator("#done-redirect")).to_be_visible(timeout=WAIT)
    expect(page.get_by_role("link", name="Continue now")).to_have_attribute("href", back)
    me.shot(shots, "redirecting")
    _, trials = _stored(site.db_url, me.token)
    assert len(trials) == 1  # stored before the page says goodbye
    page.clock.run_for(5_000)
    page.wait_for_url(back, timeout=WAIT)


def test_a_busy_server_is_asked_again_after_its_retry_after_not_sooner(site, new_page):
    """A 503 with Retry-After: the page waits that long (on its fake clock), then asks again."""
    page = new_page()
    me = ParticipantPage(page, site.url)
    me.open()
    me.consent_and_read()
    asked: list[str] = []

    def busy_once(route: Route) -> None:
        asked.append(route.request.url)
        if len(asked) == 1:
            route.fulfill(status=503, headers={"retry-after": "4"},
                          json={"detail": "the server is busy simulating trials"})  # fmt: skip
        else:
            route.continue_()

    page.route(re.compile(r"/api/p/[^/]+/trial(\?|$)"), busy_once)  # with its view id
    me.answer_questions()
    expect(page.locator("#notice")).to_be_visible(timeout=WAIT)
    assert len(asked) == 1
    page.clock.run_for(3_900)  # the page's backoff alone would have asked again at 0.5 s
    page.wait_for_timeout(200)
    assert len(asked) == 1
    page.clock.run_for(400)
    me.watch_clip(1)
    assert len(asked) == 2
    expect(page.locator("#notice")).to_be_hidden()
