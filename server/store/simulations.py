"""Storing a simulation run as a study: the simulated humans are its participants.

Each simulated human type is one participant (external id ``sim:<type>``)
who meets every robot (the study's within-subject conditions) for the run's
interactions; every interaction is a trial with its trajectory. So
``influence export``, ``influence analyze`` and ``influence train-bc`` read
a run like any other study. The study is closed: nobody can join it.
"""

from __future__ import annotations

import secrets
from collections.abc import Sequence

from sqlalchemy.orm import Session

from server.sim import scenarios
from server.sim.records import Interaction
from server.store import trials
from server.store.models import Event, Participant, Study
from server.store.studies import create_study
from server.study.config import ConditionConfig, StudyConfig
from server.study.steps import DoneStep


def run_config(
    name: str, robots: Sequence[str], interactions: int, seed: int, setting: str
) -> StudyConfig:
    return StudyConfig(
        name=name,
        title=f"Simulated humans with {', '.join(robots)} robots (seed {seed})",
        settings=[setting],
        trials_per_setting=interactions,
        conditions=[ConditionConfig(name=r, planner=r) for r in robots],
        within=list(robots) if len(robots) > 1 else None,
        seed=seed,
        questions=[],
        consent="Simulated participants: `influence simulate` ran this study; nobody took part.",
    )


def store_run(
    session: Session,
    name: str,
    robots: Sequence[str],
    human_types: Sequence[str],
    interactions: int,
    seed: int,
    records: Sequence[Interaction],
    people: dict[str, dict[str, float]] | None = None,
) -> Study:
    """Write the run into a new, closed study named ``name``; returns it. ``people``: the
    parameters of its humans drawn from a population, kept for the replay."""
    setting = records[0].setting if records else "highway"
    study = create_study(session, run_config(name, robots, interactions, seed, setting))
    study.state = "closed"
    sc = scenarios.get(setting)
    conditions = {c.name: c for c in study.conditions_of(1)}
    for arrival, human in enumerate(human_types):
        own = [x for x in records if x.human == human]
        schedule = [
            {"setting": setting, "interaction": x.number, "condition": x.robot, "seed": x.seed}
            for x in own
        ]
        p = Participant(
            study_id=study.id,
            token=secrets.token_urlsafe(24),
            external_id=f"sim:{human}",
            external={"simulated": human},
            arrival=arrival,
            # As for a participant: the condition of the first trial (the robot met first).
            condition_id=conditions[own[0].robot if own else robots[0]].id,
            study_version=1,
            status="completed",
            step=DoneStep(outcome="completed"),
            schedule=schedule,
            memory={},
            score=0.0,
            preview=False,
        )
        session.add(p)
        session.flush()
        for k, x in enumerate(own):
            trials.save(
                session, p, schedule[k], x.episode(sc), kind="simulated", index=k, seed=x.seed,
                request_id=f"sim-{study.id}-{arrival}-{k}",
                timing={"tick_ms": None, "late_ticks": 0, "complete": True},
            )  # fmt: skip
    session.add(
        Event(
            study_id=study.id,
            kind="simulated",
            data={
                "robots": list(robots),
                "humans": list(human_types),
                "interactions": interactions,
                "seed": seed,
                "people": dict(people or {}),
            },
        )
    )
    return study
