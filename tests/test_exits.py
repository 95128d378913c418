"""Exits and links over real HTTP, on SQLite and PostgreSQL: every ending's exit, a study
that takes no one answering with a readable page, placeholder codes flagged, no MTurk,
and the recruiter's ids and bonuses in the exports."""

from __future__ import annotations

import csv
import io

import httpx
import pytest
from pydantic import ValidationError
from sqlalchemy import func, select

from server.store.auth import create_experimenter
from server.store.db import make_engine, session_factory, transaction
from server.store.exports import stream
from server.store.models import Participant, SurveyResponse
from server.store.studies import set_state
from server.study.config import StudyConfig
from tests.conftest import ADMIN_PASSWORD
from tests.participant_client import Walker
from tests.studies import create_open_study

PASSWORD = ADMIN_PASSWORD  # the admin fixture's (conftest)
COMPLETE = "https://app.prolific.com/submissions/complete?cc=C0FFEE"


def _sessions(url: str):
    return session_factory(make_engine(url))


def _make(url: str, **kw) -> None:
    with transaction(_sessions(url)) as s:
        create_open_study(s, StudyConfig(**kw))


def _state(url: str, name: str, state: str) -> None:
    with transaction(_sessions(url)) as s:
        set_state(s, name, state)


def _participants(url: str) -> int:
    with _sessions(url)() as s:
        return s.scalar(select(func.count()).select_from(Participant))


EXITS = {
    "completed": {"code": "C0FFEE", "redirect_url": COMPLETE},
    "screened_out": {"code": "SCR33N"},
    "declined": {"code": "N0C0NS"},
    "full": {
        "code": "FU11",
        "redirect_url": "https://app.prolific.com/submissions/complete?cc=FU11",
    },
}


def test_every_ending_shows_its_own_configured_exit(http, live):
    _make(live.db_url, name="ends", trials_per_setting=1, **EXITS)
    declined = Walker(http, "ends", PROLIFIC_PID="no")
    r = declined.post("consent", {"request_id": "decline-1", "agree": False})
    assert r.json()["step"] == {"kind": "done", "outcome": "withdrawn"}
    content = r.json()["content"]
    assert (content["code"], content["redirect_url"]) == ("N0C0NS", None)
    screened = Walker(http, "ends", PROLIFIC_PID="wrong")
    screened.consent()
    screened.instructions()
    screened.answer(correct=False)
    screened.answer(correct=False)
    assert screened.state["content"]["code"] == "SCR33N"
    done = Walker(http, "ends", PROLIFIC_PID="yes")
    done.qualify()
    done.finish()
    assert done.state["status"] == "completed"
    assert (done.state["content"]["code"], done.state["content"]["redirect_url"]) == (
        "C0FFEE",
        COMPLETE,
    )


def test_a_paused_closed_or_unknown_study_link_is_a_page_a_person_can_read(http, live):
    _make(live.db_url, name="shut", full={"code": "FU11"})
    _state(live.db_url, "shut", "paused")
    page = http.get("/s/shut", params={"PROLIFIC_PID": "p"})
    assert page.status_code == 403 and page.headers["content-type"].startswith("text/html")
    assert "This study is paused" in page.text and "try again later" in page.text
    assert "FU11" not in page.text  # a pause is not an ending: no code
    api = http.post("/api/studies/shut/start", json={"params": {"PROLIFIC_PID": "p"}})
    assert (
        api.status_code == 403 and api.json()["reason"] == "paused" and api.json()["exit"] is None
    )
    _state(live.db_url, "shut", "closed")
    page = http.get("/s/shut", params={"PROLIFIC_PID": "p"})
    assert page.status_code == 403 and "This study has closed" in page.text
    assert '<span class="code" id="exit-code">FU11</span>' in page.text
    api = http.post("/api/studies/shut/start", json={"params": {"PROLIFIC_PID": "p"}})
    assert api.json()["reason"] == "closed" and api.json()["exit"]["code"] == "FU11"
    unknown = http.get("/s/nosuch")
    assert unknown.status_code == 404 and "There is no study at this address" in unknown.text
    assert _participants(live.db_url) == 0


def test_a_get_of_the_study_link_creates_nobody_and_its_page_starts_with_a_post(http, live):
    for _ in range(3):
        r = http.get("/s/demo", params={"PROLIFIC_PID": "once", "SESSION_ID": "s"})
        assert r.status_code == 200 and '<script type="module" src="/static/js/start.js">' in r.text
    assert _participants(live.db_url) == 0
    script = http.get("/static/js/start.js").text
    assert 'method: "POST"' in script and "/start`" in script


def test_the_experimenter_sees_which_exits_still_use_placeholder_codes(admin, live):
    _make(live.db_url, name="fresh")
    _make(live.db_url, name="ready", **EXITS)
    assert admin.get("/api/admin/studies/fresh").json()["placeholder_exits"] == [
        "completed",
        "screened_out",
        "declined",
        "full",
    ]
    assert admin.get("/api/admin/studies/ready").json()["placeholder_exits"] == []


def test_mturk_is_refused_with_the_reason_and_offered_nowhere(admin, live):
    with pytest.raises(ValidationError, match="MTurk is not supported"):
        StudyConfig(name="mt", recruitment="mturk")
    r = admin.post("/api/admin/studies", json={"name": "mt", "recruitment": "mturk"})
    assert r.status_code == 422
    assert "security policy" in r.json()["errors"][0]["message"]
    assert set(admin.get("/api/admin/studies/demo/links").json()) == {
        "participant",
        "prolific",
        "preview",
    }


def test_exports_carry_prolific_study_and_session_ids_and_the_bonus_csv(admin, live):
    _make(live.db_url, name="pay", trials_per_setting=1, bonus={"per_point": 0.01, "max": 2.0})
    ids = {"PROLIFIC_PID": "5f0c0ffee", "STUDY_ID": "st-1", "SESSION_ID": "se-1"}
    w = Walker(admin, "pay", **ids)
    w.qualify()
    w.finish()
    quitter = Walker(admin, "pay", PROLIFIC_PID="quit", STUDY_ID="st-1", SESSION_ID="se-2")
    quitter.qualify()  # not completed: no bonus
    long = list(csv.DictReader(io.StringIO(admin.get("/api/admin/studies/pay/export/long").text)))
    assert len(long) == 3 and {(r["study_id"], r["session_id"]) for r in long} == {("st-1", "se-1")}
    wide = list(csv.DictReader(io.StringIO(admin.get("/api/admin/studies/pay/export/wide").text)))
    assert [(r["study_id"], r["session_id"]) for r in wide] == [("st-1", "se-1"), ("st-1", "se-2")]
    bonus = admin.get("/api/admin/studies/pay/export/bonus").text
    score = w.state["score"]
    cents = min(200, round(100 * score * 0.01))
    assert cents > 0, score
    amount = f"{cents // 100}.{cents % 100:02d}"
    assert bonus == f"5f0c0ffee,{amount}\n"  # no header: Prolific's bulk-bonus form
    as_json = admin.get("/api/admin/studies/pay/export/bonus", params={"format": "json"}).json()
    assert as_json == [{"participant_id": "5f0c0ffee", "amount": amount}]
    none = admin.get("/api/admin/studies/demo/export/bonus")
    assert none.status_code == 422 and "no bonus rate" in none.json()["detail"]
    codebook = admin.get("/api/admin/studies/pay/export/codebook").text
    for line in ("long,study_id,string", "wide,session_id,string", "bonus,amount,string"):
        assert line in codebook


QUALITY = {
    "frame_median_ms": 16.7, "frame_p95_ms": 18.0, "frame_max_ms": 40.1, "dropped_frames": 2,
    "hidden_ms": 0.0, "blur_events": 0, "replays": 1, "viewport_w": 1280, "viewport_h": 720,
    "device_pixel_ratio": 2.0,
}  # fmt: skip


def _choose(w: Walker, quality: dict | None) -> httpx.Response:
    # One page load (one view): fetching the clip again is then not a second viewing.
    k = w.http.get(f"/api/p/{w.token}/trial", params={"view": f"view-{w.token[:8]}"}).json()[
        "trial"
    ]
    body = {"request_id": f"choice-{k}-{w.token[:8]}", "trial": k, "choice": "pass",
            "reaction_ms": 500, "quality": quality}  # fmt: skip
    return w.post("choice", body)


@pytest.fixture
def clocked_admin(clocked):  # type: ignore[no-untyped-def]
    """``admin`` on the ``clocked`` server: (signed-in client, server, clock)."""
    live, clock = clocked
    with transaction(_sessions(live.db_url)) as s:
        create_experimenter(s, "ada", PASSWORD, admin=True)
    with httpx.Client(base_url=live.url, timeout=60) as http:
        r = http.post("/api/admin/token", json={"username": "ada", "password": PASSWORD})
        http.headers["authorization"] = f"Bearer {r.json()['token']}"
        yield http, live, clock


def test_stimulus_quality_reaches_the_long_export_and_flags_the_monitor(clocked_admin):
    admin, live, clock = clocked_admin
    _make(live.db_url, name="seen", settings=["highway"], trials_per_setting=2)
    clean, hidden = Walker(admin, "seen", PROLIFIC_PID="clean"), Walker(admin, "seen")
    for w in (clean, hidden):
        w.qualify()
    # At a person's pace (the clip plays before the choice): a script's would be flagged.
    clock.advance(30)
    bad = _choose(clean, {**QUALITY, "device_pixel_ratio": 0})
    assert bad.status_code == 422 and "device_pixel_ratio" in bad.json()["detail"]
    assert _choose(clean, QUALITY).status_code == 200
    assert _choose(hidden, {**QUALITY, "hidden_ms": 2500.0, "blur_events": 2}).status_code == 200
    long = list(csv.DictReader(io.StringIO(admin.get("/api/admin/studies/seen/export/long").text)))
    assert {k: long[0][k] for k in QUALITY} == {k: str(v) for k, v in QUALITY.items()}
    assert long[1]["hidden_ms"] == "2500.0" and long[1]["blur_events"] == "2"
    people = admin.get("/api/admin/studies/seen/monitor").json()["people"]
    flags = {p["external_id"]: p["quality"] for p in people}
    assert flags["prolific:clean"] == {"flag": "ok", "reasons": []}
    assert flags[None]["flag"] == "check"
    assert flags[None]["reasons"] == [
        "tab hidden during a clip (up to 2.5 s)",
        "window lost focus 2 times during clips",
    ]
    codebook = admin.get("/api/admin/studies/seen/export/codebook").text
    for column in QUALITY:
        assert f"long,{column}," in codebook


def test_survey_answers_are_checked_item_by_item_and_stored_once(http, live):
    survey = [
        {"id": "age", "kind": "number", "text": "Age?", "min": 18, "max": 100},
        {"id": "trust", "kind": "likert", "text": "I trusted it."},
        {"id": "note", "kind": "text", "text": "Anything else?", "required": False,
         "max_length": 10},
    ]  # fmt: skip
    _make(live.db_url, name="ask", settings=["highway"], trials_per_setting=1, survey=survey)
    w = Walker(http, "ask")
    w.qualify()
    w.finish()
    assert w.step == {"kind": "survey"} and w.state["status"] == "in-progress"
    assert [i["id"] for i in w.state["content"]["items"]] == ["age", "trust", "note"]
    good = {"age": 30, "trust": "Agree", "note": None}
    cases = [
        ({**good, "age": 12}, "survey item 'age': the answer must be from 18.0 to 100.0"),
        ({**good, "age": "old"}, "survey item 'age': the answer must be a number"),
        ({**good, "trust": "Yes"}, "survey item 'trust': the answer must be one of"),
        ({**good, "note": "far too long"}, "survey item 'note': at most 10 characters"),
        ({"age": 30, "note": None}, "survey item 'trust': an answer is required"),
        ({**good, "colour": "red"}, "survey: no item(s) colour"),
    ]
    for answers, message in cases:
        r = w.post("survey", {"request_id": rid_for(answers), "answers": answers})
        assert r.status_code == 422 and message in r.json()["detail"], (answers, r.text)
    for _ in range(2):  # the same request twice: stored once
        r = w.post("survey", {"request_id": "survey-once", "answers": good})
        assert r.status_code == 200 and r.json()["step"]["outcome"] == "completed"
    with _sessions(live.db_url)() as s:
        rows = s.execute(select(SurveyResponse.item, SurveyResponse.answer)).all()
    assert sorted(rows) == [("age", "30"), ("note", None), ("trust", "Agree")]
    with _sessions(live.db_url)() as s:  # the wide export reads answers while it streams
        wide = list(csv.DictReader(io.StringIO("".join(stream(s, "ask", "wide", "csv")))))
    assert [(r["survey_age"], r["survey_trust"], r["survey_note"]) for r in wide] == [
        ("30.0", "6", "")
    ]


def rid_for(answers: dict) -> str:
    return "survey-" + str(abs(hash(str(sorted(answers.items(), key=str)))))[:20]


def test_attention_checks_and_surveys_are_validated_with_named_errors():
    with pytest.raises(ValidationError, match="a choice needs its options"):
        StudyConfig(name="x", survey=[{"id": "g", "kind": "choice", "text": "Gender?"}])
    with pytest.raises(ValidationError, match="item ids must be unique"):
        StudyConfig(name="x", survey=[{"id": "a", "kind": "text", "text": "?"}] * 2)
    with pytest.raises(ValidationError, match="positions must be below 37"):
        StudyConfig(name="x", attention_checks={"count": 1, "positions": [40]})
    with pytest.raises(ValidationError, match="one position per check"):
        StudyConfig(name="x", attention_checks={"count": 2, "positions": [3]})
    config = StudyConfig(name="x", attention_checks={"count": 2})
    assert config.trials == 38
