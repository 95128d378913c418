"""Reading stored trajectories back: what driving cloning learns from."""

from __future__ import annotations

from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from server.store.errors import NotFound
from server.store.models import Participant, Study, Trajectory, Trial


def complete_drives(session: Session, study: str, setting: str) -> list[dict[str, Any]]:
    """Every complete stored trajectory of ``setting`` in ``study`` (excluded people left out).

    Each: participant id, condition, interaction number, states, controls.
    """
    if session.scalar(select(Study.id).where(Study.name == study)) is None:
        raise NotFound(f"no study named {study!r}")
    rows = session.execute(
        select(
            Trial.participant_id,
            Trial.condition,
            Trial.interaction,
            Trajectory.states,
            Trajectory.controls,
        )
        .join(Trajectory, Trajectory.trial_id == Trial.id)
        .join(Participant, Trial.participant_id == Participant.id)
        .join(Study, Participant.study_id == Study.id)
        .where(
            Study.name == study,
            Trial.setting == setting,
            Trajectory.complete,
            ~Participant.excluded,
        )
        .order_by(Trial.participant_id, Trial.index)
    ).all()
    keys = ("participant", "condition", "interaction", "states", "controls")
    return [dict(zip(keys, r, strict=True)) for r in rows]
