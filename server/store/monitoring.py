"""What experimenters watch: counts, per-participant progress and quality flags, exclusions.

Recruitment ids are shown as the study's pseudonyms (the exports' own) to a viewer, and as
recorded to editors and owners (``roles.RAW_IDS_ON_MONITOR``): the participant number on
the page is in every export, so a raw id beside it would undo the exports' pseudonyms.
"""

from __future__ import annotations

from datetime import UTC
from typing import Any

import pandas as pd
from sqlalchemy import func, select
from sqlalchemy.orm import Session

from server.store import audit, quality, roles
from server.store.errors import Invalid, NotFound
from server.store.exports import pseudonym
from server.store.models import PARTICIPANT_STATUSES, Condition, Event, Participant, Trial
from server.store.studies import get_study, study_config
from server.store.trials import passed

# Arrivals get a condition once they pass the questions; until then they are counted here.
UNASSIGNED = "(not yet assigned)"
PAGE = 100  # participants a monitor page lists
MAX_PAGE = 500


def monitor(
    session: Session, name: str, offset: int = 0, limit: int = PAGE, role: str = "viewer"
) -> dict[str, Any]:
    """Counts by status and condition over everyone, and one page of (non-preview) participants.

    The page polls this every few seconds, so its size is bounded whatever the study's.
    ``role``: the caller's in the study, which decides whether ids are raw or pseudonyms.
    """
    study = get_study(session, name)
    raw = roles.at_least(role, roles.RAW_IDS_ON_MONITOR)
    counted = (Participant.study_id == study.id, ~Participant.preview)
    by_status = dict.fromkeys(PARTICIPANT_STATUSES, 0)
    by_condition: dict[str, dict[str, int]] = {}
    for condition, status, n in session.execute(
        select(Condition.name, Participant.status, func.count())
        .outerjoin(Condition, Participant.condition_id == Condition.id)
        .where(*counted)
        .group_by(Condition.name, Participant.status)
        .order_by(Condition.name)
    ):
        by_status[status] += n
        name = UNASSIGNED if condition is None else condition
        by_condition.setdefault(name, dict.fromkeys(PARTICIPANT_STATUSES, 0))[status] = n
    excluded = session.scalar(
        select(func.count()).select_from(Participant).where(*counted, Participant.excluded)
    )
    rows = session.execute(
        select(Participant, Condition.name)
        .outerjoin(Condition, Participant.condition_id == Condition.id)
        .where(*counted)
        .order_by(Participant.arrival)
        .offset(offset)
        .limit(min(limit, MAX_PAGE))
    ).all()
    seen = quality.evidence(session, [p for p, _ in rows])
    floor = study_config(study).min_median_reaction_ms
    people = []
    for p, condition in rows:
        e = seen[p.id]
        done = e.trials
        elapsed = (
            p.last_seen.replace(tzinfo=UTC) - p.created_at.replace(tzinfo=UTC)
        ).total_seconds()
        people.append(
            {
                "id": p.id,
                "arrival": p.arrival,
                "external_id": p.external_id
                if raw
                else pseudonym(study.pseudonym_key, p.external_id),
                "condition": condition,
                "latin_row": p.latin_row,
                "status": p.status,
                "excluded": p.excluded,
                "step": p.step.model_dump(mode="json"),
                "trials_done": done,
                "trials": len(p.schedule),
                "score": p.score,
                "last_seen": p.last_seen.isoformat(),
                "seconds_per_trial": round(elapsed / done, 1) if done else None,
                "mean_reaction_ms": e.mean_reaction_ms,
                "median_reaction_ms": e.median_reaction_ms,
                "quality": e.flag(floor),
            }
        )
    total = sum(by_status.values())
    return {
        "study": study.name,
        "state": study.state,
        "version": study.version,
        "participants": total,
        "by_status": by_status,
        "by_condition": by_condition,
        "screened_out": by_status["screened-out"],
        "timed_out": by_status["timed-out"],
        "excluded": excluded,
        "ids": "raw" if raw else "pseudonyms",
        "people": people,
        "page": {"offset": offset, "limit": min(limit, MAX_PAGE), "total": total},
    }


def choices(session: Session, name: str) -> pd.DataFrame:
    """Every counted trial of study ``name`` (excluded and preview participants and
    attention checks left out).

    Columns: participant, setting, condition, interaction, passed (0/1: chose to pass
    online, went first live or simulated), status (the participant's): what
    ``analysis.curves`` draws the monitor's pass % curves from (completers only, by default).
    """
    study_id = get_study(session, name).id
    rows = session.execute(
        select(Trial, Participant.status)
        .join(Participant, Trial.participant_id == Participant.id)
        .where(
            Participant.study_id == study_id,
            ~Participant.preview,
            ~Participant.excluded,
            ~Trial.attention,
        )
    )
    columns = ["participant", "setting", "condition", "interaction", "passed", "status"]
    return pd.DataFrame(
        [(t.participant_id, t.setting, t.condition, t.interaction, int(passed(t)), status)
         for t, status in rows],
        columns=columns,
    )  # fmt: skip


def set_excluded(
    session: Session, name: str, participant_id: int, excluded: bool, reason: str,
    actor: audit.Actor = audit.SYSTEM,
) -> Participant:  # fmt: skip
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
        audit.record(session, actor, p.study_id, "excluded" if excluded else "included",
                     participant=p.id, reason=reason)  # fmt: skip
    return p


def participant_in(session: Session, name: str, participant_id: int) -> Participant:
    """Participant ``participant_id`` of study ``name`` (404 for anyone else's)."""
    study = get_study(session, name)
    p = session.get(Participant, participant_id)
    if p is None or p.study_id != study.id:
        raise NotFound(f"study {name!r} has no participant {participant_id}")
    return p
