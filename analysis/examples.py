"""Example interactions for the report's Figure 4 layout, from the database (online trials
re-simulated from their seeds, live and simulated ones as recorded)."""

from __future__ import annotations

from typing import Any

import pandas as pd

from server.sim import scenarios
from server.store.db import make_engine, reader_factory
from server.store.replay import trajectory


def examples(db_url: str, trials: pd.DataFrame, per_condition: int = 2) -> list[dict[str, Any]]:
    """Per condition, one participant's first and last interaction in the first setting.

    The setting is the highway when the data has it (the paper's Figure 4),
    else the first listed. Trials come from the long export (``analysis.load``).
    """
    data = trials[trials["excluded"] != 1]
    if data.empty:
        return []
    setting = "highway" if (data["setting"] == "highway").any() else str(data["setting"].iloc[0])
    sc = scenarios.get(setting).to_dict()
    chosen = []
    for condition, own in data[data["setting"] == setting].groupby("condition", sort=True):
        person = own[own["participant"] == own["participant"].min()].sort_values("interaction")
        picks = [person.iloc[0], person.iloc[-1]][:per_condition]
        for row, label in zip(picks, ("first interaction", "last interaction"), strict=False):
            chosen.append((str(condition), label, int(row["participant"]), int(row["trial"])))
    engine = make_engine(db_url)
    try:
        with reader_factory(engine)() as session:
            return [
                {
                    "condition": condition,
                    "label": f"{label} ({chosen_choice(data, pid, index)})",
                    "scenario": sc,
                    "states": trajectory(session, pid, index)[:, :, :2].round(3).tolist(),
                }
                for condition, label, pid, index in chosen
            ]
    finally:
        engine.dispose()


def chosen_choice(data: pd.DataFrame, participant: int, index: int) -> str:
    """The online choice, or for a live or simulated trial who went first."""
    row = data[(data["participant"] == participant) & (data["trial"] == index)]
    if not len(row):
        return ""
    choice = row["choice"].iloc[0]
    return str(choice) if pd.notna(choice) else f"{row['first'].iloc[0]} first"
