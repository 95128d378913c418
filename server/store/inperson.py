"""The in-person participant's steps: practice drives, then live trials, one transaction each.

A live trial is simulated outside any transaction (it takes the
interaction's real duration) and stored when it ends, with its whole
trajectory; a drive cut short (the page disconnected) is stored as
incomplete and the session moves on, so nothing of what happened is lost.
"""

from __future__ import annotations

import hashlib
import hmac
import secrets
from dataclasses import dataclass, replace
from datetime import UTC, datetime, timedelta

from sqlalchemy import or_, select, update
from sqlalchemy.orm import Session, sessionmaker

from server.sim.episode import Episode
from server.store import trials
from server.store.db import clock_of, transaction
from server.store.errors import Conflict
from server.store.models import Event, Participant, Study, Trial
from server.store.participants import (
    config_of,
    expect,
    finish,
    load,
    memory_key,
    move,
    touch,
    trial_spec,
)
from server.study.steps import DriveStep, PracticeStep, SurveyStep
from server.study.trial import TrialSpec

TRACKER_LABEL = b"\x00live-tracker-secrets"  # unlike any recruitment id a pseudonym is made of
HOLD_MARGIN_S = 30.0  # past a drive's own length: a worker that died mid-drive frees it then


def hold(
    factory: sessionmaker[Session], token: str, seconds: float, instance: str
) -> datetime | None:
    """Reserve the participant for a drive of ``seconds`` run by the server process
    ``instance`` (``store.instances``); None if one is running already.

    One UPDATE, so two workers (or pages) cannot both win; storing the drive, or
    ``let_go``, frees the participant again. Returns the time the hold runs out, which
    also names the drive (``drive_key``, ``feed``).
    """
    with transaction(factory) as session:
        now = clock_of(session).now()
        until = now + timedelta(seconds=seconds + HOLD_MARGIN_S)
        taken = session.execute(
            update(Participant)
            .where(
                Participant.token == token,
                or_(Participant.driving_until.is_(None), Participant.driving_until < now),
            )
            .values(driving_until=until, driving_on=instance)
        )
        return until if taken.rowcount == 1 else None


def _micros(ts: datetime) -> int:
    """A hold's time as whole microseconds (SQLite gives it back without its UTC zone)."""
    aware = ts if ts.tzinfo else ts.replace(tzinfo=UTC)
    return (aware - datetime(1970, 1, 1, tzinfo=UTC)) // timedelta(microseconds=1)


def drive_key(token: str, until: datetime) -> str:
    """The name of one drive (one hold) across worker processes; not the link itself."""
    return hashlib.sha256(f"drive:{token}:{_micros(until)}".encode()).hexdigest()[:24]


@dataclass(frozen=True)
class Feed:
    """A running drive as the lab's motion tracker may feed it, from any worker."""

    drive: str  # ``drive_key``: what the workers' messages about it are addressed to
    secret: str
    index: int
    practice: bool
    setting: str

    def admits(self, secret: str | None) -> bool:
        return bool(secret) and hmac.compare_digest(self.secret.encode(), str(secret).encode())


def feed(session: Session, token: str, now: datetime) -> Feed | None:
    """The drive running now for ``token`` in a study with a motion tracker, else None.

    Its secret is derived, not stored: an HMAC of the link and the drive's hold under a
    key of its own, itself an HMAC of the study's random key (``studies.pseudonym_key``,
    which never leaves the server) with a label no pseudonym is made from. So every
    worker finds the same secret for the same drive, a new drive has a new one, and
    nothing of it is kept once the drive is stored.
    """
    p = session.scalar(select(Participant).where(Participant.token == token))
    if p is None or p.driving_until is None or not isinstance(p.step, PracticeStep | DriveStep):
        return None
    until = p.driving_until if p.driving_until.tzinfo else p.driving_until.replace(tzinfo=UTC)
    if until <= now or not config_of(session, p).in_person.tracker:
        return None
    key = session.scalar(select(Study.pseudonym_key).where(Study.id == p.study_id))
    own = hmac.new(bytes.fromhex(str(key)), TRACKER_LABEL, hashlib.sha256).digest()
    message = f"{token}:{_micros(until)}".encode()
    secret = hmac.new(own, message, hashlib.sha256).hexdigest()[:32]
    practice = isinstance(p.step, PracticeStep)
    index = p.step.run if isinstance(p.step, PracticeStep) else p.step.index
    setting = p.schedule[0 if practice else index]["setting"]
    return Feed(drive_key(token, until), secret, index, practice, setting)


def let_go(factory: sessionmaker[Session], token: str, instance: str) -> None:
    """Free the participant of a drive that ends without being stored, if the hold is
    still ``instance``'s: one taken since by another process is left alone."""
    with transaction(factory) as session:
        session.execute(
            update(Participant)
            .where(Participant.token == token, Participant.driving_on == instance)
            .values(driving_until=None, driving_on=None)
        )


def practice_seed(p: Participant, run: int) -> int:
    return int(p.schedule[0]["seed"]) ^ (0x5EED + run) if p.schedule else run


def next_drive(
    session: Session, token: str
) -> tuple[Participant, str, int, TrialSpec | None, bool]:
    """The drive to run now: ``(participant, setting, seed, spec, tracked)``.

    ``spec`` is None for practice; ``tracked``: the study takes positions from a motion tracker.
    """
    p = load(session, token)
    at = p.step
    if not isinstance(at, PracticeStep | DriveStep):
        raise Conflict(f"there is no drive at this step (the current step is {at.kind!r})")
    tracked = config_of(session, p).in_person.tracker
    if isinstance(at, PracticeStep):
        setting = p.schedule[0]["setting"]
        return p, setting, practice_seed(p, at.run), None, tracked
    spec = trial_spec(session, p, at.index)
    return p, spec.setting, spec.seed, spec, tracked


def record_practice(
    factory: sessionmaker[Session], token: str, run: int, points: float, complete: bool
) -> Participant:
    """Log a practice drive; on to the trials once one scored enough, or the runs are used up."""
    with transaction(factory) as session:
        p = load(session, token, for_update=True)
        expect(p, PracticeStep, run=run)
        rules = config_of(session, p).in_person
        touch(session, p)
        p.driving_until, p.driving_on = None, None
        session.add(
            Event(
                study_id=p.study_id,
                participant_id=p.id,
                kind="practice",
                data={"run": run, "points": points, "complete": complete},
            )
        )
        passed = complete and points >= (rules.practice_points or 0.0)
        if passed or run + 1 >= rules.practice_runs:
            move(p, DriveStep(index=0))
        else:
            move(p, PracticeStep(run=run + 1))
        return p


def record_drive(
    factory: sessionmaker[Session],
    token: str,
    index: int,
    spec: TrialSpec,
    result: Episode,
    tick_ms: list[float],
    late_ticks: int,
    complete: bool,
) -> tuple[Participant, Trial]:
    """Store one live trial and its trajectory, then move to the next drive or the end."""
    with transaction(factory) as session:
        p = load(session, token, for_update=True)
        expect(p, DriveStep, index=index)
        p.driving_until, p.driving_on = None, None
        planned = p.schedule[index]
        if result.robot_memory_after:
            p.memory = {**p.memory, memory_key(planned): result.robot_memory_after}
        trial = trials.save(
            session, p, planned, replace(result, metrics={**result.metrics, "complete": complete}),
            kind="live", index=index, seed=spec.seed, scored=complete,
            # Random, like the page's: a guessable id would let anyone else's request claim it.
            request_id=f"live-{secrets.token_urlsafe(16)}",
            timing={"tick_ms": tick_ms, "late_ticks": late_ticks, "complete": complete},
        )  # fmt: skip
        touch(session, p)
        if not complete:
            session.add(
                Event(
                    study_id=p.study_id,
                    participant_id=p.id,
                    kind="drive-incomplete",
                    data={"trial": index, "steps": len(tick_ms)},
                )
            )
        if index + 1 < len(p.schedule):
            move(p, DriveStep(index=index + 1))
        elif config_of(session, p).survey:
            move(p, SurveyStep())
        else:
            finish(session, p)
        return p, trial
