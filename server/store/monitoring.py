"""What experimenters watch: counts, per-participant progress, exclusions."""

from __future__ import annotations

from datetime import UTC
from typing import Any

import pandas as pd
from sqlalchemy import func, select
from sqlalchemy.orm import Session

from server.store import audit
from server.store.errors import Invalid, NotFound
from server.store.models import PARTICIPANT_STATUSES, Condition, Event, Participant, Trial
from server.store.studies import get_study
from server.store.trials import passed

# Arrivals get a condition once they pass the questions; until then they are counted here.
UNASSIGNED = "(not yet assigned)"
PAGE = 100  # participants a monitor page lists
MAX_PAGE = 500


def monitor(session: Session, name: str, offset: int = 0, limit: int = PAGE) -> dict[str, Any]:
    """Counts by status and condition over everyone, and one page of (non-preview) participants.

    The page polls this every few seconds, so its size is bounded whatever the study's.
    """
    study = get_study(session, name)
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
    ids = [p.id for p, _ in rows]
    done_by = {
        pid: (n, rt)
        for pid, n, rt in session.execute(
            select(Trial.participant_id, func.count(), func.avg(Trial.reaction_ms))
            .where(Trial.participant_id.in_(ids))
            .group_by(Trial.participant_id)
        )
    }
    seen_by = {
        row[0]: row[1:]
        for row in session.execute(
            select(
                Trial.participant_id,
                func.count(Trial.frame_p95_ms),
                func.max(Trial.hidden_ms),
                func.sum(Trial.blur_events),
                func.max(Trial.frame_p95_ms),
            )
            .where(Trial.participant_id.in_(ids))
            .group_by(Trial.participant_id)
        )
    }
    people = []
    for p, condition in rows:
        done, mean_rt = done_by.get(p.id, (0, None))
        elapsed = (
            p.last_seen.replace(tzinfo=UTC) - p.created_at.replace(tzinfo=UTC)
        ).total_seconds()
        people.append(
            {
                "id": p.id,
                "arrival": p.arrival,
                "external_id": p.external_id,
                "condition": condition,
                "latin_row": p.latin_row,
                "status": p.status,
                "excluded": p.excluded,
                "step": p.step,
                "trials_done": done,
                "trials": len(p.schedule),
                "score": p.score,
                "last_seen": p.last_seen.isoformat(),
                "seconds_per_trial": round(elapsed / done, 1) if done else None,
                "mean_reaction_ms": None if mean_rt is None else round(float(mean_rt), 1),
                "quality": quality_flag(*seen_by.get(p.id, (0, None, None, None))),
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
        "people": people,
        "page": {"offset": offset, "limit": min(limit, MAX_PAGE), "total": total},
    }


# A clip played with a 95th-percentile frame interval above this looked choppy (20 fps).
CHOPPY_P95_MS = 50.0


def quality_flag(
    measured: int, hidden_ms: float | None, blurs: int | None, p95_ms: float | None
) -> dict[str, Any]:
    """Whether the participant's clips were seen as shown: "ok", "check" (with the reasons)
    or None when their page measured nothing (no trial yet, or a bot)."""
    if not measured:
        return {"flag": None, "reasons": []}
    reasons = []
    if hidden_ms:
        reasons.append(f"tab hidden during a clip (up to {hidden_ms / 1000:.1f} s)")
    if blurs:
        reasons.append(f"window lost focus {blurs} time{'s' if blurs > 1 else ''} during clips")
    if p95_ms is not None and p95_ms > CHOPPY_P95_MS:
        reasons.append(f"choppy playback (95th-percentile frame {p95_ms:.0f} ms)")
    return {"flag": "check" if reasons else "ok", "reasons": reasons}


def choices(session: Session, name: str) -> pd.DataFrame:
    """Every counted trial of study ``name`` (excluded and preview participants and
    attention checks left out).

    Columns: participant, setting, condition, interaction, passed (0/1: chose to pass
    online, went first live or simulated): what ``analysis.curves`` draws the monitor's
    pass % curves from.
    """
    study_id = get_study(session, name).id
    rows = session.scalars(
        select(Trial)
        .join(Participant, Trial.participant_id == Participant.id)
        .where(
            Participant.study_id == study_id,
            ~Participant.preview,
            ~Participant.excluded,
            ~Trial.attention,
        )
    )
    columns = ["participant", "setting", "condition", "interaction", "passed"]
    return pd.DataFrame(
        [(t.participant_id, t.setting, t.condition, t.interaction, int(passed(t))) for t in rows],
        columns=columns,
    )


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
