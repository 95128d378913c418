"""Storing one interaction of a participant: the one place a trial row is written, for
every kind (``online``, ``live``, ``simulated``; see ``models.Trial``)."""

from __future__ import annotations

from typing import Any

from sqlalchemy.orm import Session

from server.sim import scenarios
from server.sim.episode import Episode
from server.sim.outcome import choice_from_first
from server.store.db import clock_of
from server.store.models import Participant, Trajectory, Trial
from server.study.trial import frames, trial_hashes


def save(
    session: Session,
    p: Participant,
    planned: dict[str, Any],
    episode: Episode,
    *,
    kind: str,
    index: int,
    seed: int,
    request_id: str,
    scored: bool = True,
    choice: str | None = None,
    reaction_ms: float | None = None,
    hashes: tuple[str, str] | None = None,
    timing: dict[str, Any] | None = None,
    extra: dict[str, Any] | None = None,
) -> Trial:
    """Add trial ``index`` of ``p`` (its ``planned`` schedule entry), the ``episode`` it
    ran, and its points to the participant's running score.

    ``scored`` false stores no points (an attention check, a drive cut short);
    ``hashes`` are the (clip, outcome) hashes of its frames when the caller has them
    already; ``timing`` (``tick_ms``, ``late_ticks``, ``complete``) keeps the episode
    step by step as a ``Trajectory`` (live and simulated trials); ``extra`` the online
    trial's own columns (attention check, how the clip was seen).
    """
    sc = scenarios.get(planned["setting"])
    points = episode.points if scored else 0.0
    p.score = round(p.score + points, 1)
    clip_hash, outcome_hash = hashes or trial_hashes(sc, frames(sc, episode.states))
    trial = Trial(
        participant_id=p.id,
        index=index,
        kind=kind,
        setting=planned["setting"],
        interaction=planned["interaction"],
        condition=planned["condition"],
        seed=seed,
        initial_state=episode.states[0].tolist(),
        memory_before=episode.robot_memory_before or {},
        memory_after=episode.stored_memory,
        clip_hash=clip_hash,
        outcome_hash=outcome_hash,
        choice=choice,
        reaction_ms=None if reaction_ms is None else float(reaction_ms),
        outcome=episode.metrics,
        points=points,
        running_score=p.score,
        request_id=request_id,
        # The app's clock, as every other stored time: the quality flags compare it with
        # the participant's arrival and their previous answer.
        answered_at=clock_of(session).now(),
        **(extra or {}),
    )
    session.add(trial)
    if timing is not None:
        states, controls = episode.states.tolist(), episode.controls.tolist()
        session.add(Trajectory(trial=trial, dt=sc.dt, states=states, controls=controls, **timing))
    return trial


def passed(t: Trial) -> bool:
    """Whether the human passed: chose to (online), or went first (live, simulated)."""
    if t.kind == "online":
        return t.choice == "pass"
    return choice_from_first(t.outcome["first"]) == "pass"
