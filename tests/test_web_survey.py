"""The post-study questionnaire and an attention check in real Chromium, and what the
exports and the analysis make of them."""

from __future__ import annotations

import csv
import io

import httpx
from playwright.sync_api import expect
from sqlalchemy import select

from analysis.load import trials as load_trials
from server.store.auth import create_experimenter
from server.store.db import make_engine, reader_factory, session_factory, transaction
from server.store.models import SurveyResponse, Trial
from server.study.config import StudyConfig
from tests.participant_page import WAIT, ParticipantPage
from tests.studies import create_open_study

SURVEY = [
    {"id": "age", "kind": "number", "text": "How old are you?", "min": 18, "max": 100},
    {"id": "licence", "kind": "choice", "text": "Do you hold a driving licence?",
     "options": ["Yes", "No"]},
    {"id": "predictable", "kind": "likert", "text": "The autonomous car was predictable."},
    {"id": "trust", "kind": "likert", "text": "I trusted the autonomous car to give way."},
    {"id": "problems", "kind": "text", "text": "Any technical problems?", "required": False},
]  # fmt: skip
PASSWORD = "correct horse battery"


def test_an_attention_check_and_the_questionnaire_in_chromium(site, new_page, shots):
    engine = make_engine(site.db_url)
    with transaction(session_factory(engine)) as s:
        create_open_study(
            s,
            StudyConfig(
                name="ask",
                settings=["highway"],
                trials_per_setting=2,
                attention_checks={"count": 1, "positions": [1], "answer": "yield"},
                survey=SURVEY,
            ),
        )
        create_experimenter(s, "ada", PASSWORD, admin=True)
    page = new_page(width=390, height=844)  # at phone width
    me = ParticipantPage(page, site.url)
    me.open("ask")
    me.consent_and_read()
    me.answer_questions()
    me.watch_clip(1, of=3)
    expect(page.locator("#attention-note")).to_be_hidden()
    me.choose("pass")
    me.watch_outcome()
    me.next()
    # The check states its right answer on screen, with the choice's own words.
    note = page.get_by_role("status").filter(has_text="Attention check")
    expect(note).to_have_text(
        "Attention check: for this clip, choose “Slow down and stay behind the autonomous car”.",
        timeout=WAIT,
    )
    me.watch_clip(2, of=3)
    me.shot(shots, "attention-check")
    score = me.score()
    me.choose("yield", keyboard=True)
    expect(page.locator("#outcome-note")).to_contain_text("you chose as asked")
    me.watch_outcome()
    assert me.score() == score  # the check changes no score
    me.next()
    me.watch_clip(3, of=3)
    me.choose("pass")
    me.watch_outcome()
    me.next()

    expect(page.get_by_role("heading", name="A few questions about the study")).to_be_visible(
        timeout=WAIT
    )
    page.get_by_label("How old are you?").fill("34")
    page.get_by_role("group", name="Do you hold a driving licence?").get_by_label("Yes").check()
    page.get_by_role("group", name="The autonomous car was predictable.").get_by_label(
        "Somewhat agree"
    ).check()
    trust = page.get_by_role("group", name="I trusted the autonomous car to give way.")
    trust.get_by_label("Strongly disagree").focus()
    page.keyboard.press("Space")  # the keyboard works too
    page.get_by_label("Any technical problems?").fill("=the clip stuttered once")
    me.shot(shots, "questionnaire")
    page.get_by_role("button", name="Submit answers").click()
    expect(page.locator("#done-code-value")).to_have_text("COMPLETE", timeout=WAIT)

    with reader_factory(engine)() as s:
        stored = s.scalars(select(Trial).order_by(Trial.index)).all()
        answers = {r.item: r.answer for r in s.scalars(select(SurveyResponse))}
    assert [(t.attention, t.attention_correct, t.interaction) for t in stored] == [
        (False, None, 1), (True, True, 0), (False, None, 2),
    ]  # fmt: skip
    assert stored[1].points == 0
    assert answers == {
        "age": "34", "licence": "Yes", "predictable": "Somewhat agree",
        "trust": "Strongly disagree", "problems": "=the clip stuttered once",
    }  # fmt: skip
    # The analysis leaves the check out unless asked.
    assert list(load_trials(site.db_url, "ask")["trial"]) == [0, 2]
    assert list(load_trials(site.db_url, "ask", attention=True)["attention"]) == [0, 1, 0]
    engine.dispose()

    with httpx.Client(base_url=site.url) as http:
        token = http.post("/api/admin/token", json={"username": "ada", "password": PASSWORD})
        http.headers["authorization"] = f"Bearer {token.json()['token']}"

        def table(name: str) -> list[dict[str, str]]:
            text = http.get(f"/api/admin/studies/ask/export/{name}").text
            return list(csv.DictReader(io.StringIO(text)))

        (wide,) = table("wide")
        assert {k: v for k, v in wide.items() if k.startswith(("survey_", "attention"))} == {
            "attention_checks": "1", "attention_passed": "1", "survey_age": "34.0",
            "survey_licence": "Yes", "survey_predictable": "5", "survey_trust": "1",
            "survey_problems": "'=the clip stuttered once",
        }  # fmt: skip
        survey = {r["item"]: (r["kind"], r["answer"], r["scale_point"]) for r in table("survey")}
        assert survey["predictable"] == ("likert", "Somewhat agree", "5")
        assert survey["age"] == ("number", "34", "")
        codebook = {(r["table"], r["column"]): r["description"] for r in table("codebook")}
        assert codebook[("wide", "survey_trust")].startswith("Likert point (1 = Strongly disagree")
        assert ("survey", "scale_point") in codebook and ("long", "attention") in codebook
