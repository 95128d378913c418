"""The participant's journey declared once (``study/steps.py``): its models type the stored
row, the API's state (and so the OpenAPI) and the bots, and every move the store makes is
one the journey has."""

from __future__ import annotations

import re
from pathlib import Path

import pydantic
import pytest
from sqlalchemy import select

from server.api.app import create_app, prepare
from server.bots import Bot
from server.store.db import make_engine, session_factory, transaction
from server.store.models import PARTICIPANT_STATUSES, Participant
from server.store.participants import move, start
from server.study import steps

WEB = Path(__file__).parents[1] / "study_web" / "js"


def test_every_step_kind_has_a_page_module_and_a_bot_handler():
    assert set(Bot.TAKES) == set(steps.KINDS)
    assert all(callable(getattr(Bot, name)) for name in Bot.TAKES.values())
    renders = re.compile(r"export function render\(section, state, page\)|export \{ render \}")
    for kind in steps.KINDS:  # js/steps/<kind>.js, exporting render(section, state, page)
        assert renders.search((WEB / "steps" / f"{kind}.js").read_text(encoding="utf-8")), kind
    page = (WEB / "participant.js").read_text(encoding="utf-8")
    mapped = re.search(r"const STEPS = \{([^}]*)\}", page)
    assert mapped is not None
    assert {k.strip() for k in mapped.group(1).split(",")} == set(steps.KINDS)
    for kind in steps.KINDS:
        assert f'import * as {kind} from "./steps/{kind}.js";' in page


def test_each_step_says_its_status_and_the_statuses_are_the_tables():
    assert [s.status for s in (steps.CheckStep(), steps.ConsentStep())] == ["started", "started"]
    assert steps.InstructionsStep().status == steps.QuestionStep(index=2).status == "consented"
    active_steps = [
        steps.PracticeStep(run=0),
        steps.DriveStep(index=1),
        steps.TrialStep(index=3, phase="outcome"),
        steps.SurveyStep(),
    ]
    for active in active_steps:
        assert active.status == "in-progress"
    assert [steps.DoneStep(outcome=o).status for o in steps.OUTCOMES] == list(steps.OUTCOMES)
    # timed-out is the one status no step implies: it overlays the step it happened at.
    implied = set(steps.ACTIVE_STATUSES) | set(steps.OUTCOMES)
    assert implied | {"timed-out"} == set(PARTICIPANT_STATUSES)


def test_steps_go_on_the_wire_as_before_without_the_details_they_lack():
    assert steps.QuestionStep(index=0).model_dump(mode="json") == {"kind": "question", "index": 0}
    retry = steps.QuestionStep(index=1, feedback="Look again.", attempts_left=1)
    assert retry.model_dump(mode="json") == {
        "kind": "question", "index": 1, "feedback": "Look again.", "attempts_left": 1,
    }  # fmt: skip
    assert steps.parse({"kind": "trial", "index": 4, "phase": "clip"}) == steps.TrialStep(
        index=4, phase="clip"
    )
    bad_steps = [
        {"kind": "lobby"},
        {"kind": "trial", "index": 0},
        {"kind": "consent", "x": 1},
        {"kind": "question", "index": -1},
        {"kind": "done", "outcome": "bored"},
    ]
    for bad in bad_steps:
        with pytest.raises(pydantic.ValidationError):
            steps.parse(bad)


def test_the_journey_only_moves_forward_and_ends_at_done():
    follows = steps.may_follow
    assert follows(steps.ConsentStep(), steps.InstructionsStep())
    assert follows(steps.QuestionStep(index=0), steps.TrialStep(index=0, phase="clip"))
    assert follows(steps.QuestionStep(index=0), steps.DoneStep(outcome="full"))
    assert not follows(steps.QuestionStep(index=0), steps.ConsentStep())
    assert not follows(steps.TrialStep(index=0, phase="clip"), steps.DriveStep(index=0))
    assert not any(follows(steps.DoneStep(outcome="completed"), s) for s in (
        steps.ConsentStep(), steps.SurveyStep(), steps.TrialStep(index=0, phase="clip"),
    ))  # fmt: skip
    assert set(steps.TRANSITIONS) == set(steps.KINDS)
    assert all(set(after) <= set(steps.KINDS) for after in steps.TRANSITIONS.values())


@pytest.fixture
def demo_db(tmp_path):  # type: ignore[no-untyped-def]
    url = f"sqlite:///{tmp_path / 'steps.db'}"
    prepare(url)  # migrated, with the demo study (open), as a server starts it
    engine = make_engine(url)
    yield session_factory(engine)
    engine.dispose()


def test_a_stored_step_is_read_back_as_its_model_and_a_move_off_the_journey_is_refused(
    demo_db,
):
    p, _ = start(demo_db, "demo", {"PROLIFIC_PID": "steps"})
    with demo_db() as session:
        stored = session.scalar(select(Participant).where(Participant.token == p.token))
        assert stored.step == steps.first(requirements=False) == steps.ConsentStep()
        with pytest.raises(RuntimeError, match="no move from step 'consent' to 'survey'"):
            move(stored, steps.SurveyStep())
        assert stored.step == steps.ConsentStep() and stored.status == "started"


def test_a_step_the_journey_does_not_have_is_never_written(demo_db):
    p, _ = start(demo_db, "demo", {"PROLIFIC_PID": "bad-step"})
    with pytest.raises(pydantic.ValidationError), transaction(demo_db) as session:
        row = session.scalar(select(Participant).where(Participant.token == p.token))
        row.step = {"kind": "lobby"}  # type: ignore[assignment]  (refused here, as set)
    with demo_db() as session:
        row = session.scalar(select(Participant).where(Participant.token == p.token))
        assert row.step == steps.ConsentStep()


def test_the_openapi_shows_the_state_step_as_the_union_of_the_step_models(tmp_path):
    spec = create_app(f"sqlite:///{tmp_path / 'o.db'}").openapi()
    schemas = spec["components"]["schemas"]
    step = schemas["State"]["properties"]["step"]
    mapping = step["discriminator"]["mapping"]
    assert step["discriminator"]["propertyName"] == "kind"
    assert set(mapping) == set(steps.KINDS)
    trial = schemas[mapping["trial"].rsplit("/", 1)[1]]
    assert trial["properties"]["phase"]["enum"] == ["clip", "outcome"]
    done = schemas[mapping["done"].rsplit("/", 1)[1]]
    assert set(done["properties"]["outcome"]["enum"]) == set(steps.OUTCOMES)
