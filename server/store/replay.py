"""Re-simulate stored trials from their seeds and memories, and report any difference."""

from __future__ import annotations

from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from server.sim import scenarios
from server.store.errors import NotFound
from server.store.models import Participant, Trial
from server.store.participants import trial_spec_before
from server.store.studies import get_study
from server.study.trial import digest, frames, run_clip, run_outcome


def replay(session: Session, study: str, participant: int | None = None) -> dict[str, Any]:
    s = get_study(session, study)
    stmt = (
        select(Trial, Participant)
        .join(Participant, Trial.participant_id == Participant.id)
        .where(Participant.study_id == s.id)
        .order_by(Participant.arrival, Trial.index)
    )
    if participant is not None:
        stmt = stmt.where(Participant.id == participant)
    checked, differences = 0, []
    for t, p in session.execute(stmt):
        spec = trial_spec_before(session, p, t)
        clip = run_clip(spec)
        out = run_outcome(spec, clip, t.choice)
        sc = scenarios.get(t.setting)
        got = {
            "clip_hash": digest(frames(sc, clip.states)),
            "outcome_hash": digest(frames(sc, out.states)),
            "outcome": out.metrics,
            "points": out.points,
            "memory_after": out.memory_after,
        }
        stored = {"clip_hash": t.clip_hash, "outcome_hash": t.outcome_hash, "outcome": t.outcome,
                  "points": t.points, "memory_after": t.memory_after}  # fmt: skip
        bad = [k for k in got if got[k] != stored[k]]
        checked += 1
        if bad:
            differences.append({"participant": p.id, "trial": t.index, "fields": bad})
    return {"study": study, "checked": checked, "differences": differences}


def trajectory(session: Session, participant: int, index: int) -> Any:
    """The stored trial's whole interaction, re-simulated: states ``(steps + 1, 2, 4)``."""
    p = session.get(Participant, participant)
    t = session.scalar(
        select(Trial).where(Trial.participant_id == participant, Trial.index == index)
    )
    if p is None or t is None:
        raise NotFound(f"participant {participant} has no trial {index}")
    spec = trial_spec_before(session, p, t)
    return run_outcome(spec, run_clip(spec), t.choice).states
