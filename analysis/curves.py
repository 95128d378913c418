"""The paper's curves: the share of participants who pass, by interaction number (Figure 2)."""

from __future__ import annotations

import numpy as np
import pandas as pd

CURVE_COLUMNS = ["setting", "condition", "interaction", "n", "pass_pct", "se_pct"]


def pass_by_interaction(trials: pd.DataFrame) -> pd.DataFrame:
    """Pass % and its standard error per setting, condition and interaction number.

    ``trials`` needs the long export's ``setting``, ``condition``,
    ``interaction`` and ``passed`` (0/1) columns. The standard error is the
    sample SD of the 0/1 choices (ddof 1) over sqrt(n), in percentage points;
    NaN where n is 1. Rows are sorted by setting, condition, interaction.
    """
    if trials.empty:
        return pd.DataFrame(columns=CURVE_COLUMNS)
    passed = trials["passed"].astype(float)
    grouped = passed.groupby(
        [trials["setting"], trials["condition"], trials["interaction"]], sort=True
    )
    out = pd.DataFrame(
        {
            "n": grouped.count(),
            "pass_pct": 100.0 * grouped.mean(),
            "se_pct": 100.0 * grouped.std(ddof=1) / np.sqrt(grouped.count()),
        }
    ).reset_index()
    out["interaction"] = out["interaction"].astype(int)
    out["n"] = out["n"].astype(int)
    return out[CURVE_COLUMNS]


def records(curves: pd.DataFrame) -> list[dict[str, object]]:
    """JSON-ready rows, NaN as None."""
    rows = curves.astype(object).where(curves.notna(), None).to_dict("records")
    return [{k: (round(v, 4) if isinstance(v, float) else v) for k, v in r.items()} for r in rows]
