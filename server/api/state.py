"""What a participant's page is shown: their step, and the words and links it needs."""

from __future__ import annotations

from typing import Any

from fastapi import Request

from server.api.schemas import State
from server.api.services import services_of
from server.sim import scenarios
from server.store import participants as ops
from server.store.models import Participant
from server.study import steps
from server.study.config import StudyConfig


def _content(request: Request, config: StudyConfig, p: Participant) -> dict[str, Any]:
    """The words and links the current step shows."""
    step = p.step
    if isinstance(step, steps.CheckStep):
        return {"requirements": config.requirements.model_dump() if config.requirements else {}}
    if isinstance(step, steps.ConsentStep):
        return {"text": config.consent}
    if isinstance(step, steps.InstructionsStep):
        scenes = services_of(request.app).scenes
        return {
            "text": config.instructions,
            "settings": config.settings,
            "scenes": {s: scenes[s] for s in config.settings},
        }
    if isinstance(step, steps.QuestionStep):
        q = config.questions[step.index]
        return {"id": q.id, "text": q.text, "options": q.options}
    if isinstance(step, steps.TrialStep):
        t = p.schedule[step.index]
        sc = scenarios.get(t["setting"])
        choices = config.texts.choice_words(t["setting"], sc.choices)
        return {"setting": t["setting"], "choices": choices, "attention": t.get("answer")}
    if isinstance(step, steps.SurveyStep):
        return {"items": [item.model_dump() for item in config.survey]}
    if isinstance(step, steps.PracticeStep | steps.DriveStep):
        rules = config.in_person
        setting = p.schedule[step.index if isinstance(step, steps.DriveStep) else 0]["setting"]
        return {
            "setting": setting,
            "practice_points": rules.practice_points,
            "practice_runs": rules.practice_runs,
        }
    if isinstance(step, steps.DoneStep):
        link = {
            "completed": config.completed,
            "screened-out": config.screened_out,
            "withdrawn": config.declined,
            "full": config.full,
            "unsupported": config.unsupported,
        }.get(step.outcome)
        exit_link = link.model_dump() if link else {}
        # The debrief explains what the study was about: for those who took part in it to
        # the end, not for someone who declined, was screened out or turned away.
        if step.outcome == "completed":
            return {"debrief": config.debrief, **exit_link}
        return exit_link
    return {}


def state_of(request: Request | Any, p: Participant) -> State:
    """The participant's state for a page (``request`` may be a WebSocket: it has ``.app``)."""
    factory = services_of(request.app).lookups
    with factory() as session:
        config = ops.config_of(session, p)
        name = ops.study_name(session, p)
    return State(
        token=p.token,
        study=name,
        title=config.title,
        status=p.status,
        step=p.step,
        score=p.score,
        trials=len(p.schedule) or config.trials,
        content=_content(request, config, p),
        texts=config.texts.model_dump(),
    )
