"""Re-simulate stored trials of every kind and report any difference from what is stored.

- **online**: the clip and the outcome again, from the trial's seed, the robot's memory
  before it and the participant's choice;
- **live**: the robot again, step by step, from the drive's recorded states (the person's
  motion is what was recorded; the robot's every control must come out the same), then
  its memory after, the measures and the points;
- **simulated**: the whole simulation run again from its seed (``influence simulate`` is
  deterministic), every trial compared with its record.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np
from sqlalchemy import select
from sqlalchemy.orm import Session

from server import planners
from server.planners.policy import Replanning
from server.sim import scenarios
from server.sim.agents import ROBOT
from server.sim.episode import Episode
from server.sim.scenarios.base import Scenario
from server.store.errors import NotFound
from server.store.models import Event, Participant, Study, Trajectory, Trial
from server.store.participants import trial_spec_before
from server.store.studies import get_study, study_config
from server.study.trial import frames, run_clip, run_outcome, trial_hashes

# (robots, humans, interactions, seed, setting, people) -> the run's interaction records
Simulate = Callable[[list[str], list[str], int, int, str, dict[str, Any] | None], list[Any]]
FIELDS = ("clip_hash", "outcome_hash", "outcome", "points", "memory_after")


def _plain(value: Any) -> Any:
    """``value`` as the database gives it back (JSON: lists, floats, None)."""
    return json.loads(json.dumps(value))


def _stored(t: Trial) -> dict[str, Any]:
    return {k: getattr(t, k) for k in FIELDS}


def _fields(sc: Scenario, episode: Episode, scored: bool = True) -> dict[str, Any]:
    """What a trial row keeps of ``episode``: the fields replay compares."""
    clip_hash, outcome_hash = trial_hashes(sc, frames(sc, episode.states))
    return {
        "clip_hash": clip_hash, "outcome_hash": outcome_hash, "outcome": episode.metrics,
        "points": episode.points if scored else 0.0, "memory_after": episode.stored_memory,
    }  # fmt: skip


def _online(session: Session, p: Participant, t: Trial) -> dict[str, Any]:
    spec = trial_spec_before(session, p, t)
    episode = run_outcome(spec, run_clip(spec), t.choice)
    return _fields(scenarios.get(t.setting), episode, scored=not t.attention)


def _live(session: Session, p: Participant, t: Trial, traj: Trajectory) -> dict[str, Any]:
    spec = trial_spec_before(session, p, t)
    sc = scenarios.get(t.setting)
    states = np.asarray(traj.states, dtype=float)
    stored_u = np.asarray(traj.controls, dtype=float)[:, ROBOT]
    planner = spec.planner_for(sc)
    memory = planner.begin_interaction(spec.memory)
    robot = Replanning(planner, [memory], [planners.restore_rng(memory, spec.seed)], stride=1)
    robot_ok = np.array_equal(states[0], sc.sample_initial(np.random.default_rng(spec.seed)))
    for k in range(len(stored_u)):
        u, _ = robot.act(states[k][None], k)
        robot_ok &= np.array_equal(u[0], stored_u[k])
    episode = Episode.measured(
        sc, states, traj.controls,
        robot_memory_after=planner.end_interaction(robot.memories[0], states),
    )  # fmt: skip
    complete = bool(traj.complete)
    episode = replace(episode, metrics={**episode.metrics, "complete": complete})
    return {**_fields(sc, episode, scored=complete), "robot_controls": bool(robot_ok)}


def _simulated_runs(
    session: Session, study: Study, simulate: Simulate | None
) -> dict[tuple[str, int], dict[str, Any]]:
    """Every trial of a stored simulation run, simulated again: ``(human, index) -> fields``."""
    event = session.scalar(
        select(Event).where(Event.study_id == study.id, Event.kind == "simulated")
    )
    if event is None or simulate is None:
        return {}
    run = event.data
    sc = scenarios.get(study_config(study).settings[0])
    records = simulate(run["robots"], run["humans"], run["interactions"], run["seed"], sc.name,
                       run.get("people"))  # fmt: skip
    return {
        (human, k): _fields(sc, x.episode(sc))
        for human in run["humans"]
        for k, x in enumerate(r for r in records if r.human == human)
    }


def replay(
    session: Session, study: str, participant: int | None = None, simulate: Simulate | None = None
) -> dict[str, Any]:
    """Every (or one participant's) stored trial of ``study`` simulated again.

    ``simulate(robots, humans, interactions, seed, setting, people)`` runs a simulation again
    (``server.humans.experiment.run_all``; the store runs no simulated human itself): without
    it, simulated trials are reported as not replayed.
    """
    s = get_study(session, study)
    stmt = (
        select(Trial, Participant, Trajectory)
        .join(Participant, Trial.participant_id == Participant.id)
        .outerjoin(Trajectory, Trajectory.trial_id == Trial.id)
        .where(Participant.study_id == s.id)
        .order_by(Participant.arrival, Trial.index)
    )
    if participant is not None:
        stmt = stmt.where(Participant.id == participant)
    rows = session.execute(stmt).all()
    simulated = (
        _simulated_runs(session, s, simulate)
        if any(t.kind == "simulated" for t, _, _ in rows)
        else {}
    )
    checked, differences, kinds = 0, [], dict.fromkeys(("online", "live", "simulated"), 0)
    for t, p, traj in rows:
        if t.kind == "online":
            got = _online(session, p, t)
        elif t.kind == "live":
            got = _live(session, p, t, traj)
        else:
            got = simulated.get(((p.external or {}).get("simulated"), t.index), {})
        stored = _stored(t)
        bad = [k for k in FIELDS if _plain(got.get(k)) != _plain(stored[k])]
        if got.get("robot_controls") is False:
            bad.append("robot_controls")
        checked += 1
        kinds[t.kind] += 1
        if bad:
            differences.append(
                {"participant": p.id, "trial": t.index, "kind": t.kind, "fields": bad}
            )
    return {"study": study, "checked": checked, "by_kind": kinds, "differences": differences}


def trajectory(session: Session, participant: int, index: int) -> Any:
    """A stored trial's whole interaction, states ``(steps + 1, 2, 4)``: an online trial's
    re-simulated from its seed and choice, a live or simulated one's as recorded."""
    p = session.get(Participant, participant)
    t = session.scalar(
        select(Trial).where(Trial.participant_id == participant, Trial.index == index)
    )
    if p is None or t is None:
        raise NotFound(f"participant {participant} has no trial {index}")
    if t.kind != "online":
        traj = session.scalar(select(Trajectory).where(Trajectory.trial_id == t.id))
        if traj is None:
            raise NotFound(f"participant {participant}'s trial {index} has no trajectory")
        return np.asarray(traj.states, dtype=float)
    spec = trial_spec_before(session, p, t)
    return run_outcome(spec, run_clip(spec), t.choice).states
