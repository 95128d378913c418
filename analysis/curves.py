"""The paper's curves: a measure by interaction number, per setting and condition (Figure 2)."""

from __future__ import annotations

import numpy as np
import pandas as pd

CURVE_COLUMNS = ["setting", "condition", "interaction", "n", "pass_pct", "se_pct"]
POOLED = "all"  # the setting name of the average across settings


def by_interaction(
    trials: pd.DataFrame, value: str, scale: float = 1.0, pooled: bool = False
) -> pd.DataFrame:
    """Mean and standard error of ``value`` per setting, condition and interaction number.

    The standard error is the sample SD (ddof 1) over sqrt(n), NaN where n
    is 1; both are multiplied by ``scale``. With ``pooled``, rows of setting
    ``"all"`` average each participant over the settings first, so their n
    counts participants (the paper's right-hand column). Columns: setting,
    condition, interaction, n, mean, se; sorted by the first three.
    """
    columns = ["setting", "condition", "interaction", "n", "mean", "se"]
    if trials.empty:
        return pd.DataFrame(columns=columns)
    frames = [trials]
    if pooled:
        per_person = (
            trials.groupby(["participant", "condition", "interaction"], sort=True)[value]
            .mean()
            .reset_index()
            .assign(setting=POOLED)
        )
        frames.append(per_person)
    data = pd.concat([f[["setting", "condition", "interaction", value]] for f in frames])
    grouped = data.groupby(["setting", "condition", "interaction"], sort=True)[value].agg(
        ["count", "mean", "std"]
    )
    out = pd.DataFrame(
        {
            "n": grouped["count"].astype(int),
            "mean": scale * grouped["mean"].astype(float),
            "se": scale * grouped["std"].astype(float) / np.sqrt(grouped["count"]),
        }
    ).reset_index()
    out["interaction"] = out["interaction"].astype(int)
    return out[columns]


def pass_by_interaction(trials: pd.DataFrame, pooled: bool = False) -> pd.DataFrame:
    """Pass % and its standard error (percentage points); needs the 0/1 ``passed`` column."""
    frame = trials.assign(passed=trials["passed"].astype(float)) if len(trials) else trials
    out = by_interaction(frame, "passed", 100.0, pooled)
    return out.rename(columns={"mean": "pass_pct", "se": "se_pct"})[CURVE_COLUMNS]


def records(curves: pd.DataFrame) -> list[dict[str, object]]:
    """JSON-ready rows, NaN as None."""
    rows = curves.astype(object).where(curves.notna(), None).to_dict("records")
    return [{k: (round(v, 4) if isinstance(v, float) else v) for k, v in r.items()} for r in rows]
