"""Training the Behavior Cloning humans: on stored trajectories, or on the synthetic set."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from sqlalchemy import select

from server.humans import synthetic
from server.humans.cloning import ClonedPolicy, features, fit
from server.sim import scenarios
from server.sim.agents import HUMAN
from server.store.db import make_engine, reader_factory
from server.store.models import Participant, Study, Trajectory, Trial

DATA = Path(__file__).with_name("data")


def parse_window(window: str) -> tuple[str, int]:
    """``"first:4"`` or ``"last:4"`` -> (side, count)."""
    side, _, count = window.partition(":")
    if side not in ("first", "last") or not count.isdigit() or int(count) < 1:
        raise ValueError(f"--interactions must be first:N or last:N (e.g. first:4), not {window!r}")
    return side, int(count)


def _select(interactions: np.ndarray, keys: np.ndarray, side: str, count: int) -> np.ndarray:
    """Rows whose interaction is among the first / last ``count`` of their key's."""
    keep = np.zeros(len(interactions), dtype=bool)
    for key in np.unique(keys):
        own = keys == key
        numbers = np.unique(interactions[own])
        chosen = numbers[:count] if side == "first" else numbers[-count:]
        keep |= own & np.isin(interactions, chosen)
    return keep


def from_database(db_url: str, study: str, window: str, setting: str = "highway") -> ClonedPolicy:
    """Fit on the human's controls in a study's stored trajectories of ``setting``.

    Trajectories are stored by in-person trials and by ``influence simulate``;
    per participant, only the first / last N interactions are used.
    """
    side, count = parse_window(window)
    sc = scenarios.get(setting)
    engine = make_engine(db_url)
    try:
        with reader_factory(engine)() as session:
            if session.scalar(select(Study.id).where(Study.name == study)) is None:
                raise ValueError(f"no study named {study!r} in {db_url}")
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
            ).all()
    finally:
        engine.dispose()
    if not rows:
        raise ValueError(
            f"study {study!r} has no complete stored {setting} trajectories to learn from "
            "(in-person trials and `influence simulate` store them)"
        )
    interactions = np.array([r[2] for r in rows])
    keys = np.array([f"{r[0]}/{r[1]}" for r in rows])
    keep = _select(interactions, keys, side, count)
    states = [np.asarray(r[3], float)[:-1] for r, k in zip(rows, keep, strict=True) if k]
    controls = [np.asarray(r[4], float)[:, HUMAN] for r, k in zip(rows, keep, strict=True) if k]
    x = features(sc, np.concatenate(states))
    u = np.concatenate(controls)
    meta = {
        "source": f"study {study}",
        "interactions": window,
        "setting": setting,
        "trajectories": int(keep.sum()),
        "samples": len(u),
        "synthetic": False,
    }
    return ClonedPolicy(fit(x, u), meta)


def synthetic_path(kind: str) -> Path:
    return DATA / f"synthetic-{kind}.csv.gz"


def from_synthetic(window: str) -> ClonedPolicy:
    """Fit on the shipped SYNTHETIC set for ``first:4`` or ``last:4``."""
    side, count = parse_window(window)
    kind = f"{side}{count}"
    path = synthetic_path(kind)
    if not path.exists():
        raise ValueError(f"no synthetic set {path.name}; shipped sets: first:4 and last:4")
    frame = pd.read_csv(path)
    states, u = synthetic.states_and_controls(frame)
    meta = {
        "source": f"SYNTHETIC drivers ({path.name}), not people",
        "interactions": window,
        "setting": "highway",
        "samples": len(u),
        "synthetic": True,
        "yield_share": synthetic.YIELD_SHARE[kind],
    }
    return ClonedPolicy(fit(features(scenarios.get("highway"), states), u), meta)
