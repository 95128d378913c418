"""The audit log: who changed what in a study, and when.

Every change to a study's configuration, state, exclusions, collaborators,
every deletion on request and every export with raw ids is written in the
same transaction as the change, so there is no change without its entry.
So is every change to an account (created, password changed or reset,
disabled or enabled, tokens revoked): those entries have no study.
"""

from __future__ import annotations

import getpass
from dataclasses import dataclass
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from server.store.db import clock_of
from server.store.models import AuditEntry


@dataclass(frozen=True)
class Actor:
    """Who did it: an account (id and name), or the command line or the server itself."""

    id: int | None
    name: str


SYSTEM = Actor(None, "system")  # the server's own changes (the demo studies)


def command_line() -> Actor:
    """The command line acts with the database's credentials: the OS user is who."""
    try:
        user = getpass.getuser()
    except Exception:  # no user name in this environment
        user = "unknown"
    return Actor(None, f"cli:{user}")


def record(
    session: Session, actor: Actor, study_id: int | None, action: str, **data: Any
) -> AuditEntry:
    entry = AuditEntry(
        study_id=study_id, actor_id=actor.id, actor=actor.name, action=action, data=data,
        created_at=clock_of(session).now(),
    )  # fmt: skip
    session.add(entry)
    return entry


def entries(session: Session, study_id: int | None, limit: int = 1000) -> list[dict[str, Any]]:
    """A study's entries, newest first; with ``study_id`` None, the accounts' entries."""
    of = AuditEntry.study_id.is_(None) if study_id is None else AuditEntry.study_id == study_id
    rows = session.scalars(select(AuditEntry).where(of).order_by(AuditEntry.id.desc()).limit(limit))
    return [
        {"id": e.id, "at": e.created_at.isoformat(), "actor": e.actor, "action": e.action,
         "data": e.data}
        for e in rows
    ]  # fmt: skip
