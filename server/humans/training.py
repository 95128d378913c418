"""Training the Behavior Cloning humans: on stored trajectories, or on the synthetic set."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from server.humans import synthetic
from server.humans.cloning import ClonedPolicy, features, fit
from server.sim import scenarios
from server.sim.agents import HUMAN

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


def from_drives(
    drives: list[dict[str, Any]], window: str, setting: str, source: str
) -> ClonedPolicy:
    """Fit on the human's controls in stored drives (``server.store.trajectories``).

    Per participant and robot, only the first / last N interactions are used.
    """
    side, count = parse_window(window)
    if not drives:
        raise ValueError(
            f"{source} has no complete stored {setting} trajectories to learn from "
            "(in-person trials and `influence simulate` store them)"
        )
    interactions = np.array([d["interaction"] for d in drives])
    keys = np.array([f"{d['participant']}/{d['condition']}" for d in drives])
    keep = _select(interactions, keys, side, count)
    chosen = [d for d, k in zip(drives, keep, strict=True) if k]
    x = features(
        scenarios.get(setting),
        np.concatenate([np.asarray(d["states"], float)[:-1] for d in chosen]),
    )
    u = np.concatenate([np.asarray(d["controls"], float)[:, HUMAN] for d in chosen])
    meta = {
        "source": source,
        "interactions": window,
        "setting": setting,
        "trajectories": len(chosen),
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
