"""A participant's way through a study, one transaction per step.

The server owns the state: the current step, the schedule and the planner
memory live in the participant's row, so a reload, a second tab or another
worker resumes at the same point. Every write carries the client's request
id, unique per participant, and is committed before it is acknowledged; a
repeated request id returns what the first one did. Every lookup of a
request id is the participant's own: an id someone else used is simply a
new request here, and never shows anything of theirs.
"""

from __future__ import annotations

import hmac
import secrets
from collections.abc import Callable
from datetime import UTC, datetime, timedelta
from typing import Any, TypeVar

from sqlalchemy import func, or_, select, update
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session, sessionmaker

from server.store import trials
from server.store.db import clock_of, transaction
from server.store.errors import Conflict, Invalid, NotFound
from server.store.models import (
    QUALITY_COLUMNS,
    Condition,
    Event,
    Participant,
    QuestionResponse,
    Study,
    StudyVersion,
    SurveyResponse,
    Trial,
)
from server.store.studies import (
    get_study,
    require_open,
    study_config,
    unavailable,
    version_config,
)
from server.study import steps
from server.study.config import ConditionConfig, StudyConfig
from server.study.schedule import build_schedule, next_slot
from server.study.steps import (
    BaseStep,
    DoneStep,
    DriveStep,
    InstructionsStep,
    PracticeStep,
    QuestionStep,
    SurveyStep,
)
from server.study.trial import CHOICES, TrialSpec

# Prolific's link parameters. MTurk's are not taken (MTurk is not supported; see the README).
EXTERNAL_KEYS = ("PROLIFIC_PID", "STUDY_ID", "SESSION_ID")
ACTIVE = steps.ACTIVE_STATUSES
CONSENT_MINUTES = 10.0  # how long an arrival left at the consent form counts as active
S = TypeVar("S", bound=BaseStep)


def _aware(ts: datetime) -> datetime:
    return ts if ts.tzinfo else ts.replace(tzinfo=UTC)


# Each recruiter's id of one attempt at the study, sent beside the person's id.
# (Participants stored as mturk:<workerId> before MTurk was dropped resume by assignmentId.)
SESSION_KEYS = {"prolific": "SESSION_ID", "mturk": "assignmentId"}


class StartedElsewhere(Conflict):
    """The recruitment id is known, but this link is not the attempt that started it."""


def external_id(params: dict[str, str]) -> str | None:
    if params.get("PROLIFIC_PID"):
        return f"prolific:{params['PROLIFIC_PID']}"
    return None


def _same_attempt(known: Participant, captured: dict[str, str]) -> bool:
    """Whether the link carries the session id the participant started with (or, where the
    recruiter sent none, none).

    A person's recruitment id alone is no secret (a Prolific id is shown to
    researchers), so it resumes nobody's session by itself.
    """
    key = SESSION_KEYS[str(known.external_id).partition(":")[0]]
    started, given = known.external.get(key), captured.get(key)
    if started is None or given is None:
        return started is None and given is None
    return hmac.compare_digest(started.encode(), given.encode())


def release_timed_out(session: Session, study: Study, now: datetime) -> int:
    """Mark participants inactive past their version's timeout; a condition slot and Latin row
    they held go back to the pool (``allocate`` counts only who is in progress or done).

    An arrival who has not consented is marked sooner, after ``CONSENT_MINUTES``
    (it holds no slot, but the monitor should not count a link opened and left
    as someone taking part).
    """
    # Each participant by the timeout of the version they started on, as every step does.
    per_version = []
    for v in study.versions:
        minutes = StudyConfig.model_validate(v.config).timeout_minutes
        idle = now - timedelta(minutes=minutes)
        unconsented = now - timedelta(minutes=min(CONSENT_MINUTES, minutes))
        per_version.append(
            (Participant.study_version == v.version)
            & or_(
                Participant.last_seen < idle,
                (Participant.status == "started") & (Participant.last_seen < unconsented),
            )
        )
    stale = session.scalars(
        select(Participant)
        .where(
            Participant.study_id == study.id,
            Participant.status.in_(ACTIVE),
            or_(*per_version),
        )
        # A row another request holds is someone active right now (it is touching them):
        # skip it rather than wait, since that request may be waiting for the study row
        # this one holds (PostgreSQL; SQLite's writers are serial anyway).
        .with_for_update(skip_locked=True)
    ).all()
    for p in stale:
        seen = p.last_seen.isoformat()
        session.add(
            Event(
                study_id=study.id,
                participant_id=p.id,
                kind="timed-out",
                data={"from": p.status, "last_seen": seen},
            )
        )
        p.status = "timed-out"
    return len(stale)


# Who holds a condition slot and a Latin row: those who passed the questions and have
# neither finished otherwise nor dropped out (a time-out gives both back).
HOLDING = ("in-progress", "completed")


def _holders(
    session: Session, study: Study, statuses: tuple[str, ...] = HOLDING
) -> dict[tuple[str, int | None], int]:
    """Slots held per (condition name, Latin row), across every version of the study.

    Counted: in progress or completed (``statuses``), neither a preview nor excluded.
    """
    rows = session.execute(
        select(Condition.name, Participant.latin_row, func.count())
        .join(Participant, Participant.condition_id == Condition.id)
        .where(
            Participant.study_id == study.id,
            Participant.status.in_(statuses),
            ~Participant.preview,
            ~Participant.excluded,
        )
        .group_by(Condition.name, Participant.latin_row)
    ).all()
    return {(name, row): n for name, row, n in rows}


def _per_condition(holders: dict[tuple[str, int | None], int]) -> dict[str, int]:
    totals: dict[str, int] = {}
    for (name, _), n in holders.items():
        totals[name] = totals.get(name, 0) + n
    return totals


def _quota_met(config: StudyConfig, holders: dict[tuple[str, int | None], int]) -> bool:
    """Whether ``holders`` fill every condition's ``target_per_condition``.

    In a within-subject design every participant meets every robot, so the
    quota counts participants: each robot is then met by ``target`` of them.
    """
    target = config.target_per_condition
    if target is None:
        return False
    if config.within:
        return sum(holders.values()) >= target
    totals = _per_condition(holders)
    return all(totals.get(c.name, 0) >= target for c in config.conditions)


def is_full(session: Session, study: Study, config: StudyConfig) -> bool:
    """Every condition's quota is held (by completers or participants in progress)."""
    return _quota_met(config, _holders(session, study))


def unavailable_reason(session: Session, study: Study) -> str | None:
    """Why ``study`` takes no new participant now (paused, closed, full), or None."""
    if study.state != "open":
        return study.state
    return "full" if is_full(session, study, study_config(study)) else None


def _lock_study(session: Session, study: Study) -> None:
    """Take the study row's lock: allocations (and arrivals) happen one at a time."""
    session.execute(update(Study).where(Study.id == study.id).values(arrivals=Study.arrivals))


def allocate(session: Session, p: Participant) -> bool:
    """Give a participant who passed the questions a condition slot and a Latin row.

    Between subjects, the condition is the one whose slots are held fewest
    (ties: the first listed) and has room under ``target_per_condition``; the
    row, within that condition, the one held fewest (ties: the lowest). Within
    subjects, one balance over the whole design: the robot order, then the
    setting order, held fewest (``schedule.next_slot``), and the condition is
    the robot met first. Declines and screen-outs never reach here, and a
    time-out gives its slot and row back, so the balance holds among the
    people who count. False (and the "full" exit) if every condition is full.
    Previews get a condition but count for nothing.
    """
    if p.condition_id is not None:  # allocated already (or started before allocation moved)
        return True
    study = session.get(Study, p.study_id)
    _lock_study(session, study)
    release_timed_out(session, study, clock_of(session).now())
    config = config_of(session, p)
    holders = _holders(session, study)
    current = [c for c in study.conditions_of(p.study_version)]
    target = config.target_per_condition
    if config.within:  # everyone meets every condition: the quota counts people
        room = current if p.preview or not _quota_met(config, holders) else []
    else:
        totals = _per_condition(holders)
        room = [c for c in current if p.preview or target is None or totals.get(c.name, 0) < target]
    if not room:
        move(p, DoneStep(outcome="full"))
        session.add(
            Event(study_id=p.study_id, participant_id=p.id, kind="full", data={"target": target})
        )
        return False
    room.sort(key=lambda c: c.id)
    name, row = next_slot(config, [c.name for c in room], holders)
    condition = next(c for c in room if c.name == name)
    p.condition_id, p.latin_row = condition.id, row
    p.schedule = build_schedule(config, p.arrival, condition.name, row)
    session.add(
        Event(
            study_id=p.study_id,
            participant_id=p.id,
            kind="allocated",
            data={"condition": condition.name, "latin_row": row},
        )
    )
    return True


def start(
    factory: sessionmaker[Session], study_name: str, params: dict[str, str], preview: bool = False
) -> tuple[Participant, bool]:
    """Start a participant, or resume the one with the same external id; True if new.

    Resuming needs the same attempt's session id too (``SESSION_KEYS``); a
    known recruitment id with another raises ``StartedElsewhere``. A study
    that is paused, closed or full raises ``Unavailable`` and stores nothing.
    The condition and the Latin row come later, once the questions are passed
    (``allocate``).
    """
    captured = {k: str(v) for k, v in params.items() if k in EXTERNAL_KEYS and v}
    with transaction(factory) as session:
        study = get_study(session, study_name)
        if params.get("preview"):
            if params["preview"] != study.preview_key:
                raise Invalid("this preview link is not valid for this study")
            preview = True
        ext = None if preview else external_id(captured)
        if ext is not None:
            known = session.scalar(
                select(Participant).where(
                    Participant.study_id == study.id, Participant.external_id == ext
                )
            )
            if known is not None:
                if not _same_attempt(known, captured):
                    raise StartedElsewhere(
                        "this study was already started from another link; go back to the "
                        "page you took part on, or ask the researchers through the recruiter"
                    )
                touch(session, known)
                return known, False
        if not preview:
            require_open(study)
        # Taking the study row's lock serialises arrivals: counts and assignment are consistent.
        arrival, free = session.execute(
            update(Study)
            .where(Study.id == study.id)
            .values(arrivals=Study.arrivals + 1)
            .returning(Study.arrivals, Study.free_arrivals)
        ).one()
        arrival -= 1
        if free and not preview:
            # A participant deleted while the study ran left this Latin row (and its seeds):
            # the newcomer takes it, and the counter stays where it was.
            arrival, rest = free[0], free[1:]
            session.execute(
                update(Study)
                .where(Study.id == study.id)
                .values(arrivals=Study.arrivals - 1, free_arrivals=rest)
            )
        now = clock_of(session).now()
        release_timed_out(session, study, now)
        config = study_config(study)
        if not preview and is_full(session, study, config):
            raise unavailable(study, "full")
        participant = Participant(
            study_id=study.id,
            token=secrets.token_urlsafe(24),
            external_id=ext,
            external=captured,
            arrival=arrival,
            condition_id=None,
            latin_row=None,
            study_version=study.version,
            status=steps.first(bool(config.requirements)).status,
            step=steps.first(bool(config.requirements)),
            schedule=[],
            memory={},
            score=0.0,
            preview=preview,
            created_at=now,
            last_seen=now,
        )
        session.add(participant)
        session.flush()
        session.add(
            Event(
                study_id=study.id,
                participant_id=participant.id,
                kind="started",
                data={"arrival": arrival, "preview": preview},
            )
        )
    return participant, True


def load_with_config(
    session: Session, token: str, for_update: bool = False
) -> tuple[Participant, StudyConfig]:
    """The participant and the configuration of their version, in one round trip (the
    choice's path reads both on every request). ``for_update`` locks the participant's
    row only, not the version's, which every participant of the study shares."""
    stmt = (
        select(Participant, StudyVersion.config)
        .join(
            StudyVersion,
            (StudyVersion.study_id == Participant.study_id)
            & (StudyVersion.version == Participant.study_version),
        )
        .where(Participant.token == token)
    )
    if for_update:
        stmt = stmt.with_for_update(of=Participant)
    row = session.execute(stmt).one_or_none()
    if row is None:
        raise NotFound("unknown participant link; check the address you were given")
    return row[0], StudyConfig.model_validate(row[1])


def at_step(p: Participant, kind: str, **fields: Any) -> bool:
    step = p.step
    return step.kind == kind and all(getattr(step, k, None) == v for k, v in fields.items())


def move(p: Participant, step: BaseStep) -> None:
    """Put ``p`` at ``step``, with the status it implies; a move the journey does not have
    (``steps.TRANSITIONS``) is a bug, refused before anything is stored."""
    if not steps.may_follow(p.step, step):
        raise RuntimeError(f"no move from step {p.step.kind!r} to {step.kind!r}")
    p.step, p.status = step, step.status


def load(session: Session, token: str, for_update: bool = False) -> Participant:
    stmt = select(Participant).where(Participant.token == token)
    if for_update:
        stmt = stmt.with_for_update()
    p = session.scalar(stmt)
    if p is None:
        raise NotFound("unknown participant link; check the address you were given")
    return p


def config_of(session: Session, p: Participant) -> StudyConfig:
    """The configuration of the version the participant started on."""
    return version_config(session, p.study_id, p.study_version)


def _condition(session: Session, p: Participant, name: str) -> ConditionConfig:
    """Condition ``name`` as the participant's own version of the study configures it."""
    return condition_in(config_of(session, p), name)


def condition_in(config: StudyConfig, name: str) -> ConditionConfig:
    return next(c for c in config.conditions if c.name == name)


def touch(session: Session, p: Participant) -> None:
    p.last_seen = clock_of(session).now()
    if p.status == "timed-out":  # they came back; the event log keeps the time-out
        p.status = p.step.status


def _seen(session: Session, p: Participant, request_id: str) -> bool:
    """Whether this participant's write ``request_id`` has been done already."""
    found = select(Event.id).where(Event.participant_id == p.id, Event.request_id == request_id)
    return session.scalar(found) is not None


def expect_step(p: Participant, kind: str, **fields: Any) -> None:
    if not at_step(p, kind, **fields):
        raise Conflict(f"this is not the current step (the current step is {p.step.kind!r})")


def expect(p: Participant, step: type[S], **fields: Any) -> S:
    """The participant's step, if it is a ``step`` with ``fields``; else ``Conflict``."""
    at = p.step
    if not isinstance(at, step) or any(getattr(at, k) != v for k, v in fields.items()):
        raise Conflict(f"this is not the current step (the current step is {at.kind!r})")
    return at


def _take_step(
    factory: sessionmaker[Session],
    token: str,
    request_id: str,
    act: Callable[[Session, Participant], None],
    kind: str,
    **fields: Any,
) -> Participant:
    """One request of a participant at step ``kind``: ``act`` on their locked row in one
    transaction. A request id already seen answers with the participant as they are (the
    page retried); any other step than ``kind`` is refused with ``Conflict``."""
    with transaction(factory) as session:
        p = load(session, token, for_update=True)
        if _seen(session, p, request_id):
            return p
        expect_step(p, kind, **fields)
        touch(session, p)
        act(session, p)
        return p


def _log(
    session: Session, p: Participant, kind: str, data: dict[str, Any], request_id: str
) -> None:
    session.add(
        Event(study_id=p.study_id, participant_id=p.id, kind=kind, data=data, request_id=request_id)
    )


def first_trial_step(config: StudyConfig) -> BaseStep:
    """Where the trials begin: a clip online; in person, practice (if any) then a drive."""
    if config.mode == "online":
        return steps.TrialStep(index=0, phase="clip")
    if config.in_person.practice_points is not None:
        return PracticeStep(run=0)
    return DriveStep(index=0)


def _begin_trials(session: Session, p: Participant, config: StudyConfig) -> None:
    """The questions are passed: a condition and a row, then the first trial (or "full")."""
    if allocate(session, p):
        move(p, first_trial_step(config))


# The requirements a study can set, by the name a check's pass/fail is stored under.
REQUIREMENT_KEYS = ("window", "pointer", "input", "fps")


def unmet(config: StudyConfig, measured: dict[str, Any]) -> list[str]:
    """The study's requirements that the measured browser falls short of (none: it
    passes), as names from ``REQUIREMENT_KEYS``."""
    req = config.requirements
    if req is None:
        return []
    out = []
    if measured["width"] < req.min_width or measured["height"] < req.min_height:
        out.append("window")
    if req.input == "fine-pointer" and measured["pointer"] != "fine":
        out.append("pointer")
    elif req.input == "keyboard-or-pointer":
        if measured["pointer"] == "none" and not measured["keyboard"]:
            out.append("input")
    if measured["fps"] < req.min_fps:
        out.append("fps")
    return out


def shortfalls(
    config: StudyConfig, measured: dict[str, Any], missing: list[str] | None = None
) -> list[str]:
    """What the participant should change for the browser to pass, in the study's words,
    with the measured values (shown to them, never stored). Empty: it passes. ``missing``:
    ``unmet(config, measured)`` when the caller has it already."""
    req, texts = config.requirements, config.texts
    if req is None:
        return []
    words = {
        "window": lambda: texts.fill(
            "fix_window",
            min_width=req.min_width,
            min_height=req.min_height,
            width=measured["width"],
            height=measured["height"],
        ),
        "pointer": lambda: texts.fix_pointer,
        "input": lambda: texts.fix_input,
        "fps": lambda: texts.fill(
            "fix_fps", fps=f"{measured['fps']:.1f}", min_fps=f"{req.min_fps:g}"
        ),
    }
    keys = unmet(config, measured) if missing is None else missing
    return [words[key]() for key in keys]


def needs(config: StudyConfig, keys: list[str]) -> list[str]:
    """What the study needs of a browser, for the ``unsupported`` exit: the requirements
    ``keys`` (all the study sets, when none is given), worded without measured values."""
    req, texts = config.requirements, config.texts
    if req is None:
        return []
    if not keys:
        keys = [
            *(["window"] if req.min_width or req.min_height else []),
            "pointer" if req.input == "fine-pointer" else "input",
            *(["fps"] if req.min_fps else []),
        ]
    words = {
        "window": texts.fill("need_window", min_width=req.min_width, min_height=req.min_height),
        "pointer": texts.need_pointer,
        "input": texts.need_input,
        "fps": texts.fill("need_fps", min_fps=f"{req.min_fps:g}"),
    }
    return [words[k] for k in keys if k in words]


def check_requirements(
    factory: sessionmaker[Session], token: str, measured: dict[str, Any], request_id: str
) -> tuple[Participant, list[str], list[str]]:
    """The browser check before consent: on to consent if it passes; otherwise the
    participant stays at the check. Returns the participant, the unmet requirements'
    names and what to change, in the study's words (both empty when it passed).

    Nothing of the measurements is stored: the person has not consented yet (and the
    consent text speaks only of choices, response times and the recruitment id). The
    event log keeps whether the check passed and, if not, which requirements were unmet
    (their names, no values). Leaving is the participant's choice (``leave_at_check``).
    A repeated request id returns the participant as they are (and, still at the check,
    what to change again: the measurements are in the request).
    """
    found: list[list[str]] = []

    def act(session: Session, p: Participant) -> None:
        config = config_of(session, p)
        missing = unmet(config, measured)
        found.extend([missing, shortfalls(config, measured, missing)])
        data: dict[str, Any] = {"passed": not missing}
        if missing:
            data["unmet"] = missing
        _log(session, p, "requirements", data, request_id)
        if not missing:
            move(p, steps.ConsentStep())

    p = _take_step(factory, token, request_id, act, "check")
    if not found:  # a repeated request: nothing was done now
        if not at_step(p, "check"):
            return p, [], []
        with factory() as session:
            config = config_of(session, p)
        missing = unmet(config, measured)
        found.extend([missing, shortfalls(config, measured, missing)])
    return p, found[0], found[1]


def leave_at_check(factory: sessionmaker[Session], token: str, request_id: str) -> Participant:
    """The participant cannot meet the requirements and chooses to leave: the
    ``unsupported`` exit. The step keeps the names of the requirements their last check
    found unmet (none if they left without a failed check) and what the study needs, in
    its words, for the page to say (the study's own values, none measured)."""

    def act(session: Session, p: Participant) -> None:
        last = session.scalar(
            select(Event.data)
            .where(Event.participant_id == p.id, Event.kind == "requirements")
            .order_by(Event.id.desc())
            .limit(1)
        )
        missing = [k for k in (last or {}).get("unmet", []) if k in REQUIREMENT_KEYS]
        _log(session, p, "unsupported", {"unmet": missing}, request_id)
        shortfalls = needs(config_of(session, p), missing)
        move(p, DoneStep(outcome="unsupported", unmet=missing, shortfalls=shortfalls))

    return _take_step(factory, token, request_id, act, "check")


def consent(
    factory: sessionmaker[Session], token: str, agree: bool, request_id: str
) -> Participant:
    def act(session: Session, p: Participant) -> None:
        _log(session, p, "consent", {"agree": agree}, request_id)
        if agree:
            move(p, InstructionsStep())
        else:
            move(p, DoneStep(outcome="withdrawn"))

    return _take_step(factory, token, request_id, act, "consent")


def acknowledge_instructions(
    factory: sessionmaker[Session], token: str, request_id: str
) -> Participant:
    def act(session: Session, p: Participant) -> None:
        _log(session, p, "instructions-read", {}, request_id)
        config = config_of(session, p)
        if config.questions:
            move(p, QuestionStep(index=0))
        else:
            _begin_trials(session, p, config)

    return _take_step(factory, token, request_id, act, "instructions")


def answer(
    factory: sessionmaker[Session], token: str, question: str, given: str, request_id: str
) -> tuple[Participant, bool | None]:
    """Record an answer; returns the participant and whether it was correct (None on a replay)."""
    with transaction(factory) as session:
        p = load(session, token, for_update=True)
        done = session.scalar(
            select(QuestionResponse).where(
                QuestionResponse.participant_id == p.id, QuestionResponse.request_id == request_id
            )
        )
        if done is not None:
            return p, done.correct
        at = expect(p, QuestionStep)
        config = config_of(session, p)
        q = config.questions[at.index]
        if question != q.id:
            raise Conflict(f"the current question is {q.id!r}, not {question!r}")
        if given not in q.options:
            raise Invalid(f"answer must be one of the question's options: {q.options}")
        attempt = 1 + (
            session.scalar(
                select(func.count())
                .select_from(QuestionResponse)
                .where(QuestionResponse.participant_id == p.id, QuestionResponse.question == q.id)
            )
            or 0
        )
        correct = given == q.answer
        session.add(
            QuestionResponse(
                participant_id=p.id,
                question=q.id,
                attempt=attempt,
                answer=given,
                correct=correct,
                request_id=request_id,
            )
        )
        touch(session, p)
        if correct:
            nxt = at.index + 1
            if nxt < len(config.questions):
                move(p, QuestionStep(index=nxt))
            else:
                _begin_trials(session, p, config)
        elif attempt >= q.attempts:
            move(p, DoneStep(outcome="screened-out"))
            session.add(
                Event(
                    study_id=p.study_id,
                    participant_id=p.id,
                    kind="screened-out",
                    data={"question": q.id, "attempts": attempt},
                )
            )
        else:
            left = q.attempts - attempt
            move(p, QuestionStep(index=at.index, feedback=q.feedback, attempts_left=left))
        return p, correct


def memory_key(trial: dict[str, Any]) -> str:
    return f"{trial['condition']}/{trial['setting']}"


def trial_spec(session: Session, p: Participant, index: int) -> TrialSpec:
    return spec_in(config_of(session, p), p, index)


def spec_in(config: StudyConfig, p: Participant, index: int) -> TrialSpec:
    """Trial ``index`` of ``p`` as their version ``config`` has it."""
    trial = p.schedule[index]
    cond = condition_in(config, trial["condition"])
    return TrialSpec(
        trial["setting"],
        cond.planner,
        dict(cond.params),
        int(trial["seed"]),
        p.memory.get(memory_key(trial)),
    )


def current_trial_spec(
    factory: sessionmaker[Session], token: str
) -> tuple[Participant, StudyConfig, TrialSpec]:
    with factory() as session:
        p, config = load_with_config(session, token)
        at = expect(p, steps.TrialStep, phase="clip")
        return p, config, spec_in(config, p, at.index)


CLIP_SHOWN = "clip-shown"


def _view_id(index: int, view: str) -> str:
    return f"view:{index}:{view}"


def clip_shown(factory: sessionmaker[Session], token: str, index: int, view: str) -> None:
    """Log that trial ``index``'s clip was sent to a page, once per ``view`` (an id each
    page load makes afresh, so a retried request is not a second viewing but a reload
    is). Each showing after the first counts as a replay of the trial (``record_choice``):
    a reload mid-clip plays the clip again, whatever the page reports.

    Logged only while the trial is unanswered; a participant elsewhere logs nothing.
    """
    try:
        with transaction(factory) as session:
            p = load(session, token)
            if not at_step(p, "trial", index=index, phase="clip"):
                return
            rid = _view_id(index, view)
            if _seen(session, p, rid):
                return
            _log(session, p, CLIP_SHOWN, {"trial": index}, rid)
    except IntegrityError:  # the same view's request at once in two threads: logged once
        pass


def reloads(session: Session, p: Participant, index: int) -> int:
    """How many more times than once trial ``index``'s clip was sent to a page."""
    shown = session.scalar(
        select(func.count())
        .select_from(Event)
        .where(
            Event.participant_id == p.id,
            Event.kind == CLIP_SHOWN,
            Event.request_id.like(_view_id(index, "%")),
        )
    )
    return max((shown or 0) - 1, 0)


def choice_spec(
    factory: sessionmaker[Session], token: str, index: int, choice: str, request_id: str
) -> tuple[int, str, TrialSpec]:
    """The trial a choice request answers, its choice and the spec to simulate it from.

    A repeated request answers what the first one committed: its trial, choice and the
    memory it started with.
    """
    with factory() as session:
        p, config = load_with_config(session, token)
        if at_step(p, "trial", index=index, phase="clip"):
            # Trial ``index`` is unanswered, so no stored trial carries this request id
            # (record_choice checks again under the row's lock): no lookup needed.
            return index, choice, spec_in(config, p, index)
        replay = find_trial(session, p, request_id)
        if replay is None:
            expect_step(p, "trial", index=index, phase="clip")  # raises: not the step
        return replay.index, replay.choice, trial_spec_before(session, p, replay)


def record_choice(
    factory: sessionmaker[Session],
    token: str,
    index: int,
    choice: str,
    reaction_ms: float,
    request_id: str,
    spec: TrialSpec,
    result: Any,
    clip_hash: str,
    outcome_hash: str,
    quality: dict[str, Any] | None = None,
) -> tuple[Participant, Trial, TrialSpec | None]:
    """Commit a trial whose outcome was simulated outside the transaction; returns the
    participant, the trial and the spec of their next trial (None after the last), which
    the caller can start simulating.

    ``quality``: how the page says the clip was seen (``QUALITY_COLUMNS``), if it measured.
    """
    if choice not in CHOICES:
        raise Invalid(f"choice must be one of {list(CHOICES)}")
    try:
        with transaction(factory) as session:
            p, config = load_with_config(session, token, for_update=True)
            # At this trial's clip no stored trial can carry the request id (see
            # choice_spec); anywhere else it may be a repeated request.
            if not at_step(p, "trial", index=index, phase="clip"):
                replay = find_trial(session, p, request_id)
                if replay is not None:
                    return p, replay, None
                expect_step(p, "trial", index=index, phase="clip")
            if spec_in(config, p, index) != spec:
                raise Conflict("the trial changed while it was being simulated; ask again")
            planned = p.schedule[index]
            attention = bool(planned.get("attention"))
            # An attention check changes neither the score nor what the robot remembers.
            if not attention:
                memory = dict(p.memory)
                memory[memory_key(planned)] = result.robot_memory_after
                p.memory = memory
            seen = {k: (quality or {}).get(k) for k in QUALITY_COLUMNS}
            # A clip sent again (a reload mid-clip, a second tab) was a replay the page
            # could not count: its counter started afresh.
            again = reloads(session, p, index)
            if again:
                seen["replays"] = (seen["replays"] or 0) + again
            trial = trials.save(
                session, p, planned, result, kind="online", index=index, seed=spec.seed,
                scored=not attention, request_id=request_id, choice=choice,
                reaction_ms=reaction_ms,
                hashes=(clip_hash, outcome_hash),
                extra={
                    "attention": attention,
                    "attention_correct": (choice == planned["answer"]) if attention else None,
                    **seen,
                },
            )  # fmt: skip
            move(p, steps.TrialStep(index=index, phase="outcome"))
            touch(session, p)
            following = spec_in(config, p, index + 1) if index + 1 < len(p.schedule) else None
            return p, trial, following
    except IntegrityError:
        with factory() as session:
            p = load(session, token)
            replay = find_trial(session, p, request_id)
            if replay is None:
                raise Conflict(f"trial {index} was already answered") from None
            return p, replay, None


def advance(factory: sessionmaker[Session], token: str, request_id: str) -> Participant:
    """From a trial's outcome to the next trial, or to the end."""

    def act(session: Session, p: Participant) -> None:
        at = expect(p, steps.TrialStep)
        nxt = at.index + 1
        _log(session, p, "next", {"from": at.index}, request_id)
        if nxt < len(p.schedule):
            move(p, steps.TrialStep(index=nxt, phase="clip"))
        elif config_of(session, p).survey:
            move(p, SurveyStep())
        else:
            finish(session, p)

    return _take_step(factory, token, request_id, act, "trial", phase="outcome")


def survey_answers(config: StudyConfig, given: dict[str, Any]) -> dict[str, str | None]:
    """The survey's answers as stored text, each checked against its item (``Invalid``
    naming the item otherwise)."""
    items = {item.id: item for item in config.survey}
    unknown = sorted(set(given) - set(items))
    if unknown:
        raise Invalid(f"survey: no item(s) {', '.join(unknown)}")
    out: dict[str, str | None] = {}
    for item in config.survey:
        value = given.get(item.id)
        if value is None or value == "":
            if item.required:
                raise Invalid(f"survey item {item.id!r}: an answer is required")
            out[item.id] = None
            continue
        if item.kind == "number":
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise Invalid(f"survey item {item.id!r}: the answer must be a number")
            low, high = item.min, item.max
            if (low is not None and value < low) or (high is not None and value > high):
                raise Invalid(f"survey item {item.id!r}: the answer must be from {low} to {high}")
            out[item.id] = f"{value:g}"
            continue
        if not isinstance(value, str):
            raise Invalid(f"survey item {item.id!r}: the answer must be text")
        choices = item.options if item.kind == "choice" else item.scale
        if item.kind in ("choice", "likert") and value not in (choices or []):
            raise Invalid(f"survey item {item.id!r}: the answer must be one of {choices}")
        if item.kind == "text" and len(value) > item.max_length:
            raise Invalid(
                f"survey item {item.id!r}: at most {item.max_length} characters, not {len(value)}"
            )
        out[item.id] = value
    return out


def submit_survey(
    factory: sessionmaker[Session], token: str, given: dict[str, Any], request_id: str
) -> Participant:
    """Store the post-study survey's answers, then the debrief."""

    def act(session: Session, p: Participant) -> None:
        answers = survey_answers(config_of(session, p), given)
        now = clock_of(session).now()
        for item, answer in answers.items():
            session.add(
                SurveyResponse(participant_id=p.id, item=item, answer=answer, created_at=now)
            )
        _log(session, p, "survey", {"items": len(answers)}, request_id)
        finish(session, p)

    return _take_step(factory, token, request_id, act, "survey")


def finish(session: Session, p: Participant) -> None:
    """The participant has done every trial: the debrief, and the event log says so.

    When every condition then has its quota of completers, the study closes itself.
    """
    move(p, DoneStep(outcome="completed"))
    session.add(
        Event(study_id=p.study_id, participant_id=p.id, kind="completed", data={"score": p.score})
    )
    if p.preview:
        return
    study = session.get(Study, p.study_id)
    config = study_config(study)
    if config.target_per_condition is None or study.state == "closed":
        return
    session.flush()
    _lock_study(session, study)
    if _quota_met(config, _holders(session, study, ("completed",))):
        session.add(
            Event(
                study_id=study.id,
                kind="study-closed",
                data={"from": study.state, "reason": "every condition has its completers"},
            )
        )
        study.state = "closed"


def trial_spec_before(session: Session, p: Participant, trial: Trial) -> TrialSpec:
    """The spec a stored trial was simulated from (its seed and the memory it started with)."""
    cond = _condition(session, p, trial.condition)
    memory = trial.memory_before or None
    return TrialSpec(trial.setting, cond.planner, dict(cond.params), int(trial.seed), memory)


def find_trial(session: Session, p: Participant, request_id: str) -> Trial | None:
    """The participant's trial stored under ``request_id`` (only ever their own)."""
    return session.scalar(
        select(Trial).where(Trial.participant_id == p.id, Trial.request_id == request_id)
    )


def study_name(session: Session, p: Participant) -> str:
    return session.get(Study, p.study_id).name


def trial_by_index(session: Session, p: Participant, index: int) -> Trial:
    t = session.scalar(select(Trial).where(Trial.participant_id == p.id, Trial.index == index))
    if t is None:
        raise NotFound(f"trial {index} has not been answered")
    return t
