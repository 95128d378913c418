"""What experimenters watch: counts, per-participant progress, exclusions."""

from __future__ import annotations

from datetime import UTC
from typing import Any

import pandas as pd
from sqlalchemy import func, select
from sqlalchemy.orm import Session

from analysis.curves import pass_by_interaction, records
from server.store.errors import Invalid, NotFound
from server.store.models import PARTICIPANT_STATUSES, Condition, Event, Participant, Trial
from server.store.studies import get_study


def monitor(session: Session, name: str) -> dict[str, Any]:
    """Counts by status and condition, and every (non-preview) participant's progress."""
    study = get_study(session, name)
    rows = session.execute(
        select(Participant, Condition.name)
        .join(Condition, Participant.condition_id == Condition.id)
        .where(Participant.study_id == study.id, ~Participant.preview)
        .order_by(Participant.arrival)
    ).all()
    trials = dict(
        session.execute(
            select(Trial.participant_id, func.count())
            .join(Participant, Trial.participant_id == Participant.id)
            .where(Participant.study_id == study.id)
            .group_by(Trial.participant_id)
        ).all()
    )
    mean_rt = dict(
        session.execute(
            select(Trial.participant_id, func.avg(Trial.reaction_ms))
            .join(Participant, Trial.participant_id == Participant.id)
            .where(Participant.study_id == study.id)
            .group_by(Trial.participant_id)
        ).all()
    )
    by_status = dict.fromkeys(PARTICIPANT_STATUSES, 0)
    by_condition: dict[str, dict[str, int]] = {}
    people = []
    for p, condition in rows:
        by_status[p.status] += 1
        by_condition.setdefault(condition, dict.fromkeys(PARTICIPANT_STATUSES, 0))[p.status] += 1
        done = trials.get(p.id, 0)
        elapsed = (
            p.last_seen.replace(tzinfo=UTC) - p.created_at.replace(tzinfo=UTC)
        ).total_seconds()
        people.append(
            {
                "id": p.id,
                "arrival": p.arrival,
                "external_id": p.external_id,
                "condition": condition,
                "status": p.status,
                "excluded": p.excluded,
                "step": p.step,
                "trials_done": done,
                "trials": len(p.schedule),
                "score": p.score,
                "last_seen": p.last_seen.isoformat(),
                "seconds_per_trial": round(elapsed / done, 1) if done else None,
                "mean_reaction_ms": round(float(mean_rt[p.id]), 1) if p.id in mean_rt else None,
            }
        )
    return {
        "study": study.name,
        "state": study.state,
        "version": study.version,
        "participants": len(people),
        "by_status": by_status,
        "by_condition": by_condition,
        "screened_out": by_status["screened-out"],
        "timed_out": by_status["timed-out"],
        "excluded": sum(p["excluded"] for p in people),
        "people": people,
        "curves": _curves(session, study.id),
    }


def _curves(session: Session, study_id: int) -> list[dict[str, Any]]:
    """Pass % by interaction number per setting and condition, excluded participants left out."""
    rows = session.execute(
        select(Trial.setting, Trial.condition, Trial.interaction, Trial.choice)
        .join(Participant, Trial.participant_id == Participant.id)
        .where(Participant.study_id == study_id, ~Participant.preview, ~Participant.excluded)
    ).all()
    frame = pd.DataFrame(rows, columns=["setting", "condition", "interaction", "choice"])
    frame["passed"] = (frame["choice"] == "pass").astype(int)
    return records(pass_by_interaction(frame))


def set_excluded(
    session: Session, name: str, participant_id: int, excluded: bool, reason: str
) -> Participant:
    """Exclude (or re-include) a participant; the reason goes to the event log."""
    if not reason.strip():
        raise Invalid("give a reason: it is kept in the event log")
    p = participant_in(session, name, participant_id)
    if p.excluded != excluded:
        p.excluded = excluded
        session.add(
            Event(
                study_id=p.study_id,
                participant_id=p.id,
                kind="excluded" if excluded else "included",
                data={"reason": reason},
            )
        )
    return p


def participant_in(session: Session, name: str, participant_id: int) -> Participant:
    """Participant ``participant_id`` of study ``name`` (404 for anyone else's)."""
    study = get_study(session, name)
    p = session.get(Participant, participant_id)
    if p is None or p.study_id != study.id:
        raise NotFound(f"study {name!r} has no participant {participant_id}")
    return p
