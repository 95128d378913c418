"""The server processes serving one database, each known by its heartbeat.

Several ``influence serve`` processes, on one host or many, may serve one database,
each with worker processes of its own. A live drive runs in the memory of one worker
process, and its hold on the participant names that process (``Participant.driving_on``).
Every process registers itself here and beats every ``beat_s``; one that has not beaten
for ``dead_after_s`` is dead (killed, or its host lost), and the drives it held are cut
by whichever live process sweeps next (``server.api.cut_drives``). A process never
sweeps its own drives, however late its own clock says its last beat was.
"""

from __future__ import annotations

import os
import secrets
import socket
from datetime import datetime, timedelta

from sqlalchemy import delete, or_, select, update
from sqlalchemy.orm import Session, sessionmaker

from server.store.db import clock_of, transaction
from server.store.models import Participant, ServerInstance
from server.study.steps import BaseStep

# A beat every few seconds costs one UPDATE; death is declared only after several missed
# beats, so a process merely slowed by load (a long GC, a busy disk) is not taken for dead.
BEAT_S = 5.0
DEAD_AFTER_S = 30.0


def _row(instance: str, now: datetime) -> ServerInstance:
    host = socket.gethostname()[:255]
    return ServerInstance(id=instance, host=host, pid=os.getpid(), started_at=now, beat_at=now)


def register(factory: sessionmaker[Session]) -> str:
    """A new process serving the database; its id, which its drives' holds carry."""
    instance = secrets.token_hex(8)
    with transaction(factory) as session:
        session.add(_row(instance, clock_of(session).now()))
    return instance


def beat(factory: sessionmaker[Session], instance: str) -> None:
    """Say the process is alive; registered anew if a sweep had taken it for dead."""
    with transaction(factory) as session:
        now = clock_of(session).now()
        found = session.execute(
            update(ServerInstance).where(ServerInstance.id == instance).values(beat_at=now)
        )
        if found.rowcount == 0:
            session.add(_row(instance, now))


def retire(factory: sessionmaker[Session], instance: str) -> None:
    """A process that stops cleanly: its drives have ended (stored or let go) already."""
    with transaction(factory) as session:
        session.execute(delete(ServerInstance).where(ServerInstance.id == instance))


def orphaned(
    session: Session, now: datetime, own: str | None, dead_after_s: float = DEAD_AFTER_S
) -> list[tuple[str, str | None, BaseStep]]:
    """``(link, process, step)`` of each participant held for a drive by a process that is
    not alive; the step is the drive's (``Drive(index=2)``).

    A hold naming no process predates the heartbeats (migration 0010); one naming a
    process that is not registered, or has not beaten for ``dead_after_s``: nobody runs
    its drive. ``own``: the sweeping process, whose own drives are running by definition.
    ``now``: by the clock the beats are stored by (a reader session has none of its own).
    """
    alive = select(ServerInstance.id).where(
        ServerInstance.beat_at >= now - timedelta(seconds=dead_after_s)
    )
    query = select(Participant.token, Participant.driving_on, Participant.step).where(
        Participant.driving_until.is_not(None),
        or_(Participant.driving_on.is_(None), Participant.driving_on.not_in(alive)),
    )
    if own is not None:
        query = query.where(or_(Participant.driving_on.is_(None), Participant.driving_on != own))
    return [(token, on, step) for token, on, step in session.execute(query)]


def take_over(
    factory: sessionmaker[Session], token: str, dead: str | None, by: str, seconds: float
) -> bool:
    """Move a dead process's hold to ``by`` for ``seconds``, if it is still the dead one's.

    One UPDATE: if the hold ran out and a page started a new drive on a live process
    meanwhile, the hold names that process and is left alone, so a sweep never cuts a
    drive that is running.
    """
    with transaction(factory) as session:
        now = clock_of(session).now()
        same = Participant.driving_on.is_(None) if dead is None else Participant.driving_on == dead
        taken = session.execute(
            update(Participant)
            .where(Participant.token == token, Participant.driving_until.is_not(None), same)
            .values(driving_on=by, driving_until=now + timedelta(seconds=seconds))
        )
        return taken.rowcount == 1


def forget_dead(factory: sessionmaker[Session], dead_after_s: float = DEAD_AFTER_S) -> int:
    """Remove the rows of dead processes that hold no drive any more; how many."""
    with transaction(factory) as session:
        now = clock_of(session).now()
        holding = select(Participant.driving_on).where(Participant.driving_on.is_not(None))
        gone = session.execute(
            delete(ServerInstance).where(
                ServerInstance.beat_at < now - timedelta(seconds=dead_after_s),
                ServerInstance.id.not_in(holding),
            )
        )
        return int(gone.rowcount or 0)
