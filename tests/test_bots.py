"""Bots over HTTP: what they do is a function of the run's seed, not of thread timing; they
take any online study (the requirements check, every question and survey item kind,
attention checks) to its exit, and a dry run takes its preview, counting no one."""

from __future__ import annotations

import json
import random
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from sqlalchemy import select

from server.api.schemas import CheckBody
from server.bots import measurements, run_bots, summary, survey_answer
from server.store.db import make_engine, reader_factory
from server.store.models import Participant, QuestionResponse, Study, SurveyResponse, Trial
from server.store.participants import shortfalls, survey_answers
from server.study.config import EXITS, Requirements, StudyConfig, SurveyItem
from tests.participant_client import Walker
from tests.studies import open_now

SMALL = {"trials_per_setting": 2, "conditions": [{"name": "a"}, {"name": "b"}], "seed": 11}


def _choices(db_url: str, study: str) -> dict[tuple[int, int, int, str], str | None]:
    """``(arrival, index, seed, setting) -> choice`` of a study's trials."""
    with reader_factory(make_engine(db_url))() as s:
        rows = s.execute(
            select(Participant.arrival, Trial.index, Trial.seed, Trial.setting, Trial.choice)
            .join(Participant, Trial.participant_id == Participant.id)
            .join(Study, Study.id == Participant.study_id)
            .where(Study.name == study)
        ).all()
    return {tuple(row[:4]): row[4] for row in rows}  # type: ignore[misc]


def test_bots_in_order_leave_the_same_trials_and_choices_one_or_three_at_a_time(admin, live):
    for name in ("one", "three"):  # the same study twice: the same trials at each arrival
        assert admin.post("/api/admin/studies", json={"name": name, **SMALL}).status_code == 201
        open_now(live.db_url, name)
    assert run_bots(live.url, "one", 6, 1, "random", seed=5)["completed"] == 6
    three = run_bots(live.url, "three", 6, 3, "random", seed=5, in_order=True)
    assert three["completed"] == 6
    one, three = _choices(live.db_url, "one"), _choices(live.db_url, "three")
    assert len(one) == 6 * 2 * 3  # six arrivals, two trials in each of three settings
    assert one == three
    assert set(one.values()) == {"yield", "pass"}  # the seed decides something


def test_bots_at_peoples_pace_react_each_at_drawn_times_and_at_a_fixed_pace_in_step(admin, live):
    for name in ("fixed", "people"):
        assert admin.post("/api/admin/studies", json={"name": name, **SMALL}).status_code == 201
        open_now(live.db_url, name)
    for name in ("fixed", "people"):
        assert run_bots(live.url, name, 3, 3, seed=2, pace=name)["completed"] == 3
    fixed, people = (
        [t.reaction_ms for t in _rows(live.db_url, name, Trial)] for name in ("fixed", "people")
    )
    assert fixed == [500.0] * 18
    assert len(people) == 18 and all(300.0 <= ms <= 4000.0 for ms in people)
    assert len(set(people)) == 18  # every reaction drawn afresh
    with pytest.raises(ValueError, match="unknown pace 'slow'"):
        run_bots(live.url, "fixed", 1, 1, pace="slow")


# ---- any study: the requirements check, every question and survey kind, attention checks ----

FULL = json.loads((Path(__file__).parent / "full_study.json").read_text(encoding="utf-8"))


def _open(admin, config: dict) -> None:
    """Create ``config`` and open it (explicitly: it may start as a draft), with a code of
    its own for every exit it does not set (a placeholder code may keep it from opening)."""
    codes = {e: {"code": f"{e}-{config['name']}"} for e in EXITS}
    config = {**codes, **config}
    assert admin.post("/api/admin/studies", json=config).status_code == 201
    r = admin.post(f"/api/admin/studies/{config['name']}/state", json={"state": "open"})
    assert r.status_code == 200


def _token(admin) -> str:
    return admin.headers["authorization"].removeprefix("Bearer ")


def _rows(db_url: str, study: str, model: Any) -> list[Any]:
    with reader_factory(make_engine(db_url))() as s:
        return list(
            s.scalars(
                select(model)
                .join(Participant, model.participant_id == Participant.id)
                .join(Study, Study.id == Participant.study_id)
                .where(Study.name == study)
            )
        )


def test_bots_with_the_answers_pass_the_check_questions_attention_checks_and_survey(admin, live):
    _open(admin, FULL)
    result = run_bots(live.url, "full", 2, 2, "random", seed=3, token=_token(admin))
    assert result["errors"] == 0, result["error_messages"]
    assert result["completed"] == 2 and result["exits"] == {"completed": 2}
    assert result["answers"] == "the study's configuration"
    for report in result["bots"]:
        assert report["exit"] == "completed" and report["code"] == FULL["completed"]["code"]
        assert report["redirect_url"] == FULL["completed"]["redirect_url"]
        assert report["trials"] == 8 and report["attention_correct"] == 2
        assert report["questions"] == {"points": 1, "your-car": 1}  # right at the first try
    monitor = admin.get("/api/admin/studies/full/monitor").json()
    assert monitor["by_status"]["completed"] == 2 and monitor["by_status"]["started"] == 0
    answered = _rows(live.db_url, "full", QuestionResponse)
    assert len(answered) == 4 and all(q.correct and q.attempt == 1 for q in answered)
    checks = [t for t in _rows(live.db_url, "full", Trial) if t.attention]
    assert len(checks) == 4 and {(t.choice, t.attention_correct) for t in checks} == {
        ("pass", True)
    }
    # Every item answered, each answer one the item takes: the store's own check passes
    # on what was stored, read back as the page sends it (numbers as numbers).
    config = StudyConfig.model_validate(FULL)
    kinds = {item.id: item.kind for item in config.survey}
    by_person: dict[int, dict[str, Any]] = {}
    for r in _rows(live.db_url, "full", SurveyResponse):
        value = float(r.answer) if kinds[r.item] == "number" and r.answer else r.answer
        by_person.setdefault(r.participant_id, {})[r.item] = value
    assert len(by_person) == 2
    for answers in by_person.values():
        assert set(answers) == set(kinds) and None not in answers.values()
        assert survey_answers(config, answers)  # raises Invalid naming a bad item


def test_naive_bots_try_the_options_in_turn_and_report_the_screen_out(admin, live):
    _open(admin, FULL)  # "points" allows one try, and its answer is not the first option
    patient = {**FULL, "name": "patient", "settings": ["highway"], "trials_per_setting": 1,
               "attention_checks": None, "survey": [],
               "questions": [{**q, "attempts": 3} for q in FULL["questions"]]}  # fmt: skip
    _open(admin, patient)
    out = run_bots(live.url, "full", 2, 2)
    assert out["errors"] == 0 and out["exits"] == {"screened-out": 2}
    assert out["answers"] == "naive (no experimenter token was given)"
    for report in out["bots"]:
        assert report["screened_out_at"] == "points" and report["questions"] == {"points": 1}
        assert report["code"] == FULL["screened_out"]["code"] and report["trials"] == 0
    by_status = admin.get("/api/admin/studies/full/monitor").json()["by_status"]
    assert by_status["screened-out"] == 2 and by_status["started"] == 0
    # With tries enough, guessing gets through: the right options are 2nd and 3rd.
    passed = run_bots(live.url, "patient", 1, 1)
    assert passed["exits"] == {"completed": 1}
    assert passed["bots"][0]["questions"] == {"points": 2, "your-car": 3}


def test_bots_report_the_full_exit_with_its_code_when_the_quota_is_held(admin, live, http):
    full = {"code": "C4FULL", "redirect_url": "https://example.org/full"}
    _open(admin, {"name": "quota", "settings": ["highway"], "trials_per_setting": 1,
                  "questions": [], "target_per_condition": 1, "full": full})  # fmt: skip
    holder = Walker(http, "quota", PROLIFIC_PID="holder")
    holder.qualify()  # in progress: holds the one place
    out = run_bots(live.url, "quota", 2, 2)
    assert out["errors"] == 0 and out["started"] == 0 and out["exits"] == {"full": 2}
    assert [(r["exit"], r["at"], r["code"]) for r in out["bots"]] == [
        ("full", "start", "C4FULL")
    ] * 2
    assert "bot 1: full, at the study link, code C4FULL" in summary(out)


def test_a_dry_run_of_a_study_with_every_feature_reaches_completed_and_counts_no_one(admin, live):
    _open(admin, FULL)
    # Paused: the preview link works whatever state the study is in (draft, paused).
    admin.post("/api/admin/studies/full/state", json={"state": "paused"})
    # --token=T, one argument: a token may begin with '-', which argparse takes for an option.
    run = subprocess.run(
        [sys.executable, "-m", "server.cli", "bots", "--url", live.url, "--dry-run", "full",
         f"--token={_token(admin)}"],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    out = run.stdout
    assert "requirements check: at least 1024x700 px, fine-pointer" in out and ": passed" in out
    assert "qualifying question 'points'" in out and "qualifying question 'your-car'" in out
    assert "8 trials: highway 2, intersection 2, roundabout 2, and 2 attention checks" in out
    assert out.count("asks 'pass'; the bot chose 'pass': right") == 2
    assert "survey, 5 items:" in out and "problems (text, optional)" in out
    completed = FULL["completed"]
    assert f"exit completed: code {completed['code']}, redirect {completed['redirect_url']}" in out
    assert "Counted participants on the monitor: 0 before the dry run, 0 after." in out
    # Nothing counts: the monitor and the exports of participants leave the preview out.
    assert admin.get("/api/admin/studies/full/monitor").json()["participants"] == 0
    for table in ("long", "wide", "questions", "survey", "bonus"):
        r = admin.get(f"/api/admin/studies/full/export/{table}", params={"format": "json"})
        assert r.json() == [], table
    with reader_factory(make_engine(live.db_url))() as s:  # ... though the bot did take it
        (p,) = s.scalars(select(Participant)).all()
    assert p.preview and p.status == "completed"


def test_bots_refuse_an_in_person_study_before_anyone_starts(admin, live):
    _open(admin, {"name": "lab", "mode": "in-person", "settings": ["highway"],
                  "trials_per_setting": 1, "questions": []})  # fmt: skip
    with pytest.raises(ValueError, match="'lab' is in-person: its drives are live"):
        run_bots(live.url, "lab", 2, 2, token=_token(admin))
    assert admin.get("/api/admin/studies/lab/monitor").json()["participants"] == 0


# ---- the pieces, against the store's own checks ----


@settings(max_examples=200, deadline=None)
@given(
    st.builds(
        Requirements,
        min_width=st.integers(0, 10_000),
        min_height=st.integers(0, 10_000),
        input=st.sampled_from(["keyboard-or-pointer", "fine-pointer"]),
        min_fps=st.floats(0, 240),
        probe_ms=st.integers(200, 10_000),
    )
)
def test_the_bots_measurements_meet_any_requirements(requirements):
    config = StudyConfig(name="x", requirements=requirements)
    sent = measurements(requirements.model_dump())
    assert CheckBody(request_id="r" * 8, **sent)  # within the check's own limits
    assert shortfalls(config, sent) == []


def _number_item(low: float | None, high: float | None) -> SurveyItem:
    if low is not None and high is not None and low > high:
        low, high = high, low
    return SurveyItem(id="i", kind="number", text="?", min=low, max=high)


bound = st.one_of(st.none(), st.floats(-1e6, 1e6))
survey_items = st.one_of(
    st.builds(SurveyItem, id=st.just("i"), kind=st.just("choice"), text=st.just("?"),
              options=st.lists(st.text(min_size=1, max_size=5), min_size=2, max_size=5)),
    st.builds(SurveyItem, id=st.just("i"), kind=st.just("likert"), text=st.just("?"),
              scale=st.lists(st.text(min_size=1, max_size=5), min_size=2, max_size=11)),
    st.builds(SurveyItem, id=st.just("i"), kind=st.just("text"), text=st.just("?"),
              max_length=st.integers(1, 2000)),
    st.builds(_number_item, bound, bound),
)  # fmt: skip


@settings(max_examples=300, deadline=None)
@given(survey_items, st.integers(0, 2**32))
def test_the_bots_survey_answers_are_ones_each_item_kind_takes(item, seed):
    config = StudyConfig(name="x", survey=[item])
    answer = survey_answer(item.model_dump(), random.Random(seed))
    assert survey_answers(config, {"i": answer})["i"] is not None  # raises Invalid if not
