"""The paper's analyses of one study's trials, for whatever the data holds.

- pass % and lane progress by interaction number, per setting and pooled (Figure 2);
- Wilcoxon signed-rank of passing at the first vs the last interaction, per
  setting and pooled, for each robot condition (section 4, online study);
- paired t-test of lane progress at the first vs the final interaction
  (section 4, in-person study);
- with several robot conditions met by the same participants (or simulated
  humans), a repeated-measures ANOVA of mean lane progress across the
  conditions with Holm-corrected paired t post hoc tests (section 5,
  Figure 4), per setting and pooled, or per group (e.g. simulated human type)
  when a group column is named.

Excluded participants are left out and counted. Every test that the data
cannot support (too few pairs, no variation) is reported with the reason
instead of a number.
"""

from __future__ import annotations

from dataclasses import asdict
from typing import Any

import numpy as np
import pandas as pd

from analysis import stats
from analysis.curves import POOLED, by_interaction, pass_by_interaction, records


def _first_last(data: pd.DataFrame, value: str) -> dict[str, pd.DataFrame]:
    """Per setting (and pooled): each participant's ``value`` at the first and last interaction.

    The last interaction is the setting's highest interaction number in the
    data; participants without both are left out of that setting.
    """
    out: dict[str, pd.DataFrame] = {}
    per_setting = []
    for setting, rows in data.groupby("setting", sort=True):
        first_n, last_n = rows["interaction"].min(), rows["interaction"].max()
        if first_n == last_n:
            continue
        wide = rows.pivot_table(
            index="participant", columns="interaction", values=value, aggfunc="mean"
        )
        pairs = wide[[first_n, last_n]].dropna()
        pairs.columns = ["first", "last"]
        out[str(setting)] = pairs
        per_setting.append(pairs)
    if len(per_setting) > 1:
        stacked = pd.concat(per_setting)
        out[POOLED] = stacked.groupby(level=0).mean()
    return out


def _safe(test, x: np.ndarray, y: np.ndarray) -> tuple[dict[str, Any], str | None]:  # type: ignore[no-untyped-def]
    try:
        result = test(x, y)
    except ValueError as exc:
        return {}, str(exc)
    fields = asdict(result)
    if not all(np.isfinite(v) for v in fields.values() if isinstance(v, float)):
        return {}, "the differences do not vary: the test is undefined"
    fields["apa"] = stats.apa(result)
    return fields, None


def first_vs_last(data: pd.DataFrame, value: str, test: str) -> list[dict[str, Any]]:
    """One row per condition and setting (and pooled): ``test`` of first against last."""
    run = stats.wilcoxon if test == "wilcoxon" else stats.paired_t
    rows = []
    for condition, own in data.groupby("condition", sort=True):
        for setting, pairs in _first_last(own, value).items():
            fields, note = _safe(run, pairs["first"].to_numpy(), pairs["last"].to_numpy())
            if "ci95" in fields:
                fields["ci_low"], fields["ci_high"] = fields.pop("ci95")
            rows.append(
                {
                    "condition": str(condition),
                    "setting": setting,
                    "measure": value,
                    "pairs": len(pairs),
                    "first_mean": float(pairs["first"].mean()) if len(pairs) else None,
                    "last_mean": float(pairs["last"].mean()) if len(pairs) else None,
                    **fields,
                    "note": note,
                }
            )
    return rows


def across_conditions(
    data: pd.DataFrame,
    value: str = "lane_progress_m",
    group: str | None = None,
    subject: str = "participant",
) -> tuple[list[dict[str, Any]], list[dict[str, Any]], list[dict[str, Any]]]:
    """RM-ANOVA of each subject's mean ``value`` across the conditions they all met.

    The subject is the participant, or for a simulation run the interaction
    number (every robot's interaction ``i`` starts from the same state).

    Returns (anova rows, post hoc rows, bar rows): one set per value of the
    ``group`` column when one is named, else per setting and over all settings.
    """
    anova, posthoc, bars = [], [], []
    if group:
        groups = list(data.groupby(group, sort=True))
    else:
        groups = list(data.groupby("setting", sort=True))
        if len(groups) > 1:
            groups.append((POOLED, data))
    for name, rows in groups:
        cell = rows.groupby([subject, "condition"], sort=True)[value].mean().reset_index()
        for condition, own in cell.groupby("condition", sort=True):
            bars.append(
                {
                    "group": str(name),
                    "condition": str(condition),
                    "n": len(own),
                    "mean": float(own[value].mean()),
                    "se": float(own[value].std(ddof=1) / np.sqrt(len(own)))
                    if len(own) > 1
                    else None,
                }
            )
        if cell["condition"].nunique() < 2:
            continue
        if cell.groupby(subject)["condition"].nunique().max() < 2:
            note = "conditions are between-subject; repeated measures need participants in several"
            anova.append({"group": str(name), "note": note})
            continue
        try:
            result = stats.rm_anova(cell, value, "condition", subject, drop_incomplete=True)
        except ValueError as exc:
            anova.append({"group": str(name), "note": str(exc)})
            continue
        fields = asdict(result)
        fields["dropped"] = list(fields["dropped"])
        anova.append({"group": str(name), **fields, "apa": stats.apa(result), "note": None})
        complete = cell[~cell[subject].astype(str).isin(result.dropped)]
        for c in stats.pairwise(complete, value, "condition", subject, "t", "holm"):
            posthoc.append({"group": str(name), **asdict(c)})
    return anova, posthoc, bars


def analyze(
    trials: pd.DataFrame, group: str | None = None, subject: str = "participant"
) -> dict[str, Any]:
    """Every analysis the data supports, as JSON-ready results (see the module docstring).

    ``group`` names a column to analyse separately; ``"human"`` is derived from
    simulated participants' ids (``sim:<type>``) when the data has no such column.
    """
    if group == "human" and "human" not in trials.columns:
        ids = trials["external_id"].astype("string")
        if not ids.str.startswith("sim:").all():
            raise ValueError("--group human needs a simulation run (ids sim:<human type>)")
        trials = trials.assign(human=ids.str.removeprefix("sim:"))
    if group is not None and group not in trials.columns:
        raise ValueError(f"no column {group!r} to group by; the columns: {', '.join(trials)}")
    if subject not in ("participant", "interaction"):
        raise ValueError("--subject must be participant or interaction")
    excluded = trials.loc[trials["excluded"] == 1, "participant"].nunique()
    incomplete = int((trials["complete"] == 0).sum()) if "complete" in trials else 0
    data = trials[trials["excluded"] != 1]
    if "complete" in data:
        data = data[data["complete"] != 0]
    within = bool(len(data)) and data.groupby("participant")["condition"].nunique().max() > 1
    pass_curves = pass_by_interaction(data, pooled=True)
    progress = by_interaction(data, "lane_progress_m", pooled=True)
    anova, posthoc, bars = across_conditions(data, group=group, subject=subject)
    return {
        "summary": {
            "trials": len(data),
            "participants": int(data["participant"].nunique()),
            "excluded_participants": int(excluded),
            "incomplete_trials": incomplete,
            "conditions": sorted(map(str, data["condition"].unique())),
            "settings": sorted(map(str, data["setting"].unique())),
            "design": "within" if within else "between",
            "group": group,
        },
        "pass_by_interaction": records(pass_curves),
        "progress_by_interaction": records(progress),
        "wilcoxon_first_last": first_vs_last(data, "passed", "wilcoxon"),
        "paired_t_first_last": first_vs_last(data, "lane_progress_m", "t"),
        "anova": anova,
        "posthoc": posthoc,
        "progress_by_condition": bars,
        "drone": drone(data),
    }


def _pairs_of(table: pd.DataFrame, names: list[str]) -> list[dict[str, Any]]:
    """Paired t of every two columns of ``table`` (rows with both present)."""
    rows = []
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            pair = table[[a, b]].dropna()
            fields, note = _safe(stats.paired_t, pair[a].to_numpy(), pair[b].to_numpy())
            fields.pop("ci95", None)
            rows.append(
                {
                    "a": a,
                    "b": b,
                    "pairs": len(pair),
                    "a_mean": float(pair[a].mean()) if len(pair) else None,
                    "b_mean": float(pair[b].mean()) if len(pair) else None,
                    **fields,
                    "note": note,
                }
            )
    return rows


def drone(data: pd.DataFrame, first: int = 8) -> dict[str, list[dict[str, Any]]]:
    """The drone crossing (section 6): the time the drone reversed, per participant.

    ``robots``: each pair of robots the same participants met, paired t of
    their mean reverse time (the paper: Stackelberg vs Belief Entropy).
    ``robots_by_interaction``: the same pairs matched by participant and
    interaction number, as the paper's t(327) pools them.
    ``first_last``: per robot, paired t of the mean over the first ``first``
    interactions against the last ``first``.
    """
    rows = data[data["setting"] == "drone"]
    out: dict[str, list[dict[str, Any]]] = {
        "robots": [],
        "robots_by_interaction": [],
        "first_last": [],
    }
    if rows.empty:
        return out
    means = rows.pivot_table(
        index="participant", columns="condition", values="robot_reversed_s", aggfunc="mean"
    )
    matched = rows.pivot_table(
        index=["participant", "interaction"],
        columns="condition",
        values="robot_reversed_s",
        aggfunc="mean",
    )
    names = sorted(map(str, means.columns))
    for key, table in (("robots", means), ("robots_by_interaction", matched)):
        out[key] = _pairs_of(table, names)
    for condition, own in rows.groupby("condition", sort=True):
        last = own["interaction"].max()
        early = own[own["interaction"] <= first].groupby("participant")["robot_reversed_s"].mean()
        late = own[own["interaction"] > last - first].groupby("participant")["robot_reversed_s"]
        pair = pd.concat([early, late.mean()], axis=1, keys=["first", "last"]).dropna()
        fields, note = _safe(stats.paired_t, pair["first"].to_numpy(), pair["last"].to_numpy())
        fields.pop("ci95", None)
        out["first_last"].append(
            {
                "condition": str(condition),
                "k": first,
                "pairs": len(pair),
                "first_mean": float(pair["first"].mean()) if len(pair) else None,
                "last_mean": float(pair["last"].mean()) if len(pair) else None,
                **fields,
                "note": note,
            }
        )
    return out
