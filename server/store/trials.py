"""Storing one interaction of a participant: the one place a trial row is written, for
every kind (``online``, ``live``, ``simulated``; see ``models.Trial``)."""

from __future__ import annotations

from typing import Any

import numpy as np
from sqlalchemy.orm import Session

from server.sim import scenarios
from server.sim.outcome import choice_from_first
from server.store.models import Participant, Trajectory, Trial
from server.study.trial import frames, trial_hashes


def save(
    session: Session,
    p: Participant,
    planned: dict[str, Any],
    *,
    kind: str,
    index: int,
    seed: int,
    states: Any,
    memory_before: dict[str, Any] | None,
    memory_after: dict[str, Any],
    outcome: dict[str, Any],
    points: float,
    request_id: str,
    choice: str | None = None,
    reaction_ms: float | None = None,
    hashes: tuple[str, str] | None = None,
    trajectory: dict[str, Any] | None = None,
    extra: dict[str, Any] | None = None,
) -> Trial:
    """Add trial ``index`` of ``p`` (its ``planned`` schedule entry) and its points to the
    participant's running score.

    ``states`` ``(T + 1, 2, 4)`` is the whole interaction; ``hashes`` the (clip, outcome)
    hashes of its frames when the caller has them already; ``trajectory`` the step-by-step
    record (controls, tick times, completeness) kept for live and simulated trials;
    ``extra`` the online trial's own columns (attention check, how the clip was seen).
    """
    sc = scenarios.get(planned["setting"])
    p.score = round(p.score + points, 1)
    clip_hash, outcome_hash = hashes or trial_hashes(sc, frames(sc, np.asarray(states)))
    trial = Trial(
        participant_id=p.id,
        index=index,
        kind=kind,
        setting=planned["setting"],
        interaction=planned["interaction"],
        condition=planned["condition"],
        seed=seed,
        initial_state=np.asarray(states[0]).tolist(),
        memory_before=memory_before or {},
        memory_after=memory_after,
        clip_hash=clip_hash,
        outcome_hash=outcome_hash,
        choice=choice,
        reaction_ms=None if reaction_ms is None else float(reaction_ms),
        outcome=outcome,
        points=points,
        running_score=p.score,
        request_id=request_id,
        **(extra or {}),
    )
    session.add(trial)
    if trajectory is not None:
        session.add(Trajectory(trial=trial, dt=sc.dt, **trajectory))
    return trial


def passed(t: Trial) -> bool:
    """Whether the human passed: chose to (online), or went first (live, simulated)."""
    if t.kind == "online":
        return t.choice == "pass"
    return choice_from_first(t.outcome["first"]) == "pass"
