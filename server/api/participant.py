"""Participant routes: start from a study link, read the current step, and answer it."""

from __future__ import annotations

import secrets
from typing import Annotated, Any

from fastapi import APIRouter, Depends, Query, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import Response
from pydantic import ValidationError

from server.api.schemas import (
    AckBody,
    AnswerBody,
    Answered,
    CheckBody,
    ChoiceBody,
    Clip,
    ConsentBody,
    Scene,
    StartBody,
    State,
    SurveyBody,
    TrialOutcome,
)
from server.api.services import ServicesDep, services_of
from server.api.state import state_of
from server.api.threads import for_trial
from server.api.timing import Phases
from server.api.web import page_for, start_page
from server.sim import scenarios
from server.store import participants as ops
from server.store.errors import NotFound
from server.store.models import Participant
from server.store.studies import get_study, study_config, unavailable
from server.study.steps import TrialStep
from server.study.texts import Texts
from server.study.trial import TrialSpec, frames, trial_hashes

router = APIRouter()


def _warm_first_trial(request: Request, p: Participant) -> None:
    """Simulate the first online trial as soon as the participant has one.

    That is once they have passed the questions (their condition and trial
    order are given then): an arrival costs no simulation, so a flood of
    anonymous arrivals cannot queue work ahead of real participants.
    """
    if p.step != TrialStep(index=0, phase="clip") or not p.schedule:
        return
    with services_of(request.app).readers() as session:
        services_of(request.app).trials.warm(ops.trial_spec(session, p, 0))


@router.get("/api/scenarios/{name}", response_model=Scene)
def scene(name: str, request: Request, services: ServicesDep) -> dict[str, Any]:
    """A road setting's geometry and a typical start, for the page to draw."""
    scenes = services.scenes
    if name not in scenes:
        raise NotFound(f"unknown setting {name!r}; known: {', '.join(scenes)}")
    return scenes[name]


def link_params(request: Request) -> dict[str, str]:
    """The study link's query parameters, held to the start body's limits."""
    try:
        return StartBody(params=dict(request.query_params)).params
    except ValidationError as exc:
        raise RequestValidationError(exc.errors()) from None


@router.get("/s/{study}", include_in_schema=False)
def study_link(
    study: str,
    request: Request,
    services: ServicesDep,
    params: Annotated[dict[str, str], Depends(link_params)],
) -> Response:
    """The recruitment link. A GET stores nothing: link previews, mail scanners and
    crawlers open links too. An open study's link is a page whose script starts (or
    resumes, by the link's recruitment ids) with a POST and goes on to the participant's
    own page; a draft, paused, closed or full study's, or an unknown one's, says so to a
    person."""
    with services.readers() as session:
        try:
            found = get_study(session, study)
        except NotFound as exc:
            return page_for(exc.message, "unknown", None, 404, Texts())
        texts = study_config(found).texts
        reason = None if "preview" in params else ops.unavailable_reason(session, found)
        if reason is not None:
            exc = unavailable(found, reason)
            return page_for(exc.message, reason, exc.exit, 403, texts)
    return start_page(texts)


@router.post("/api/studies/{study}/start", response_model=State)
def start(study: str, body: StartBody, request: Request, services: ServicesDep) -> State:
    p, _ = ops.start(services.sessions, study, body.params)
    return state_of(request, p)


@router.get("/api/p/{token}", response_model=State)
def current(token: str, request: Request, services: ServicesDep) -> State:
    with services.readers() as session:
        p = ops.load(session, token)
    return state_of(request, p)


@router.post("/api/p/{token}/check", response_model=State)
def check(token: str, body: CheckBody, request: Request, services: ServicesDep) -> State:
    """The requirements check: on to consent, or (still at the check) what to change in
    ``content.shortfalls``, worded for the participant, and ``content.unmet``, the
    requirements' names. Check again, or leave with ``/leave``."""
    measured = body.model_dump(exclude={"request_id"})
    factory = services.sessions
    p, unmet, short = ops.check_requirements(factory, token, measured, body.request_id)
    state = state_of(request, p)
    if unmet:
        state.content |= {"unmet": unmet, "shortfalls": short}
    return state


@router.post("/api/p/{token}/leave", response_model=State)
def leave(token: str, body: AckBody, request: Request, services: ServicesDep) -> State:
    """At the requirements check: the participant cannot meet them and leaves, with the
    ``unsupported`` exit's code and redirect."""
    return state_of(request, ops.leave_at_check(services.sessions, token, body.request_id))


@router.post("/api/p/{token}/consent", response_model=State)
def consent(token: str, body: ConsentBody, request: Request, services: ServicesDep) -> State:
    p = ops.consent(services.sessions, token, body.agree, body.request_id)
    return state_of(request, p)


@router.post("/api/p/{token}/instructions", response_model=State)
def instructions(token: str, body: AckBody, request: Request, services: ServicesDep) -> State:
    p = ops.acknowledge_instructions(services.sessions, token, body.request_id)
    _warm_first_trial(request, p)
    return state_of(request, p)


@router.post("/api/p/{token}/answer", response_model=Answered)
def answer(token: str, body: AnswerBody, request: Request, services: ServicesDep) -> dict[str, Any]:
    p, correct = ops.answer(services.sessions, token, body.question, body.answer, body.request_id)
    _warm_first_trial(request, p)
    return {"correct": correct, "state": state_of(request, p).model_dump()}


# The trial routes are async so that waiting for a simulation holds no thread: a sync
# route waiting on the pool held one of anyio's threads, and with a few dozen
# participants waiting for clips every other request (a choice) queued behind them.
# Their database work runs on the trial routes' own threads (server.api.threads).


@router.get("/api/p/{token}/trial", response_model=Clip)
async def trial_clip(
    token: str,
    request: Request,
    services: ServicesDep,
    view: Annotated[str | None, Query(pattern=r"^[A-Za-z0-9_-]{8,40}$")] = None,
) -> dict[str, Any]:
    """The clip of the current trial: frames of the start of the interaction, and its road.

    ``view``: an id the page makes afresh on each load, so that its retries of this
    request count once; every other time the clip is sent (a reload mid-clip, a second
    tab, a request without ``view``) counts as a replay of the trial.
    """
    p, config, spec = await for_trial(request, ops.current_trial_spec, services.lookups, token)
    # Both outcomes are simulated with the clip, while the participant watches it.
    clip, _ = await services.trials.simulated(spec)
    sc = scenarios.get(spec.setting)
    index = ops.expect(p, TrialStep).index
    await for_trial(
        request, ops.clip_shown, services.sessions, token, index,
        view or secrets.token_urlsafe(12),
    )  # fmt: skip
    return {
        "trial": index,
        "of": len(p.schedule),
        "setting": spec.setting,
        "interaction": p.schedule[index]["interaction"],
        "scenario": services.geometry[spec.setting],
        "dt": sc.dt,
        "frames": frames(sc, clip.states),
        "choices": config.texts.choice_words(spec.setting, sc.choices),
        "score": p.score,
        # An attention check: the choice it asks for, stated on screen.
        "attention": p.schedule[index].get("answer"),
    }


@router.post("/api/p/{token}/choice", response_model=TrialOutcome)
async def choice(
    token: str, body: ChoiceBody, request: Request, services: ServicesDep, response: Response
) -> dict[str, Any]:
    """Commit the participant's choice and return the outcome of the interaction."""
    factory, cache = services.sessions, services.trials
    phases = Phases()
    index, picked, spec = await for_trial(
        request, ops.choice_spec, services.lookups, token, body.trial, body.choice,
        body.request_id,
    )  # fmt: skip
    phases.mark("lookup")
    # Simulated outside any transaction (usually already done while the clip played).
    _, outcomes = await cache.simulated(spec)
    phases.mark("simulation")
    result = outcomes[picked]
    sc = scenarios.get(spec.setting)
    all_frames = frames(sc, result.states)
    hashes = trial_hashes(sc, all_frames)
    phases.mark("frames")
    quality = body.quality.model_dump() if body.quality else None
    _, trial, following = await for_trial(
        request, ops.record_choice, factory, token, index, picked, body.reaction_ms,
        body.request_id, spec, result, *hashes, quality=quality,
    )  # fmt: skip
    phases.mark("commit")
    if following is not None:
        cache.warm(following)
    response.headers["server-timing"] = phases.header()
    return _outcome(trial, all_frames[sc.clip_steps :])


@router.get("/api/p/{token}/outcome", response_model=TrialOutcome)
async def outcome(token: str, request: Request, services: ServicesDep) -> dict[str, Any]:
    """The outcome of the trial just answered, again (after a reload at the outcome step)."""
    trial, spec = await for_trial(request, _answered, request, token)
    sc = scenarios.get(spec.setting)
    _, outcomes = await services.trials.simulated(spec)
    return _outcome(trial, frames(sc, outcomes[trial.choice].states)[sc.clip_steps :])


def _answered(request: Request, token: str) -> tuple[Any, TrialSpec]:
    with services_of(request.app).readers() as session:
        p = ops.load(session, token)
        at = ops.expect(p, TrialStep, phase="outcome")
        trial = ops.trial_by_index(session, p, at.index)
        return trial, ops.trial_spec_before(session, p, trial)


def _outcome(trial: Any, outcome_frames: list[Any]) -> dict[str, Any]:
    return {
        "attention": trial.attention,
        "attention_correct": trial.attention_correct,
        "trial": trial.index,
        "setting": trial.setting,
        "choice": trial.choice,
        "frames": outcome_frames,
        "points": trial.points,
        "running_score": trial.running_score,
        "outcome": trial.outcome,
    }


@router.post("/api/p/{token}/survey", response_model=State)
def survey(token: str, body: SurveyBody, request: Request, services: ServicesDep) -> State:
    p = ops.submit_survey(services.sessions, token, body.answers, body.request_id)
    return state_of(request, p)


@router.post("/api/p/{token}/next", response_model=State)
def next_step(token: str, body: AckBody, request: Request, services: ServicesDep) -> State:
    return state_of(request, ops.advance(services.sessions, token, body.request_id))
