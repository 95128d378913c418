"""Deleting a participant's data on request (a withdrawal under data-protection law).

The participant's row goes, and with it, through the schema's ON DELETE
CASCADE, their trials, trajectories, question responses and events; what
remains is one audit entry that names the internal participant number and
what was removed, never the recruitment id. While the study runs (open or
paused), the participant's condition slot and Latin-square row (arrival
number) go back to the pool for the next arrival; after it is closed the
data still goes, but nothing is refilled.
"""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Any

from sqlalchemy import delete, func, or_, select
from sqlalchemy.orm import Session

from server.store import audit
from server.store.db import clock_of
from server.store.errors import Conflict, Invalid, NotFound
from server.store.models import Event, Participant, QuestionResponse, Study, Trial
from server.store.participants import HOLDING
from server.store.studies import get_study

RECRUITERS = ("prolific", "mturk")


def _aware(ts: datetime) -> datetime:
    return ts if ts.tzinfo else ts.replace(tzinfo=UTC)  # SQLite drops the (UTC) zone


def find(session: Session, study: Study, external_id: str | None, token: str | None) -> Participant:
    """The study's participant with this recruitment id (``prolific:X``, or the bare ``X``)
    or participant token; 404 if there is none."""
    if bool(external_id) == bool(token):
        raise Invalid("give either the participant's recruitment id or their token")
    mine = Participant.study_id == study.id
    if token:
        found = list(session.scalars(select(Participant).where(mine, Participant.token == token)))
    else:
        ext = str(external_id).strip()
        names = [ext] if ":" in ext else [f"{r}:{ext}" for r in RECRUITERS]
        found = list(
            session.scalars(
                select(Participant).where(mine, or_(*(Participant.external_id == n for n in names)))
            )
        )
    if not found:
        raise NotFound(f"study {study.name!r} has no participant with that id")
    if len(found) > 1:
        raise Conflict("that id is known from both Prolific and MTurk; prefix it (prolific:...)")
    return found[0]


def _count(session: Session, model: Any, pid: int) -> int:
    return session.scalar(
        select(func.count()).select_from(model).where(model.participant_id == pid)
    )


def delete_participant(
    session: Session,
    name: str,
    *,
    external_id: str | None = None,
    token: str | None = None,
    actor: audit.Actor = audit.SYSTEM,
) -> dict[str, Any]:
    """Delete everything stored about one participant; what was removed, without their id."""
    study = get_study(session, name, for_update=True)  # serialises with arrivals
    p = find(session, study, external_id, token)
    now = clock_of(session).now()
    if p.driving_until is not None and _aware(p.driving_until) > now:
        # The running drive would store its trial for someone who no longer exists.
        raise Conflict("a live drive of this participant is running; delete once it has ended")
    removed = {
        "participant": p.id,
        "trials": _count(session, Trial, p.id),
        "responses": _count(session, QuestionResponse, p.id),
        "events": _count(session, Event, p.id),
    }
    running = study.state != "closed"
    # A holder's condition place and Latin row are counted from the rows that exist, so
    # deleting the row gives them back. While the study still takes people the next
    # arrival also takes the arrival number, and with it the same trial seeds, so the
    # replacement meets exactly what the deleted participant met.
    freed = running and not p.preview and p.status in HOLDING
    if freed:
        study.free_arrivals = sorted([*study.free_arrivals, p.arrival])
    pid = p.id
    session.expunge(p)
    session.execute(delete(Participant).where(Participant.id == pid))
    audit.record(session, actor, study.id, "participant-deleted", **removed, slot_freed=freed)
    return {**removed, "slot_freed": freed}
