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

- with the robot conditions between subjects (each participant met one),
  Mann-Whitney U and Welch's t of each participant's pass % (online trials) or
  mean lane progress (in person, simulated), per setting and pooled, and a
  mixed ANOVA of the same measure by interaction number (robot between,
  interaction within).

Only completers are analysed unless ``include_incomplete``: participants whose
status is not ``completed`` (withdrawn, timed out, still in progress) are left
out, and so are excluded participants always; ``results["sample"]`` counts who
was left out and why. The Wilcoxon's p is exact up to ``stats.EXACT_MAX``
non-zero pairs (its Z is the normal approximation's, as SPSS prints it). Every
test the data cannot support (too few pairs, no variation) is reported with the
reason instead of a number, and every test too small to read at face value
carries a ``warning`` (``stats.small_sample``).
"""

from __future__ import annotations

import itertools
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
        ends = rows[rows["interaction"].isin((first_n, last_n))]
        wide = ends.groupby(["participant", "interaction"])[value].mean().unstack("interaction")
        pairs = wide.reindex(columns=[first_n, last_n]).dropna()
        pairs.columns = ["first", "last"]
        out[str(setting)] = pairs
        per_setting.append(pairs)
    if len(per_setting) > 1:
        stacked = pd.concat(per_setting)
        out[POOLED] = stacked.groupby(level=0).mean()
    return out


# How the analysis computes the Wilcoxon's p (``stats.wilcoxon``): exact where n is small.
WILCOXON_METHOD: stats.Method = "auto"


def _safe(test, x: np.ndarray, y: np.ndarray) -> tuple[dict[str, Any], str | None]:  # type: ignore[no-untyped-def]
    try:
        result = test(x, y)
    except ValueError as exc:
        return {}, str(exc)
    fields = asdict(result)
    if not all(np.isfinite(v) for v in fields.values() if isinstance(v, float)):
        return {}, "the differences do not vary: the test is undefined"
    fields["apa"] = stats.apa(result)
    fields["warning"] = stats.small_sample(result)
    return fields, None


def _wilcoxon(x: np.ndarray, y: np.ndarray) -> stats.Wilcoxon:
    return stats.wilcoxon(x, y, method=WILCOXON_METHOD)


def first_vs_last(data: pd.DataFrame, value: str, test: str) -> list[dict[str, Any]]:
    """One row per condition and setting (and pooled): ``test`` of first against last."""
    run = _wilcoxon if test == "wilcoxon" else stats.paired_t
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
            note = ("conditions are between-subject: see the between-subject comparison; "
                    "repeated measures need participants in several")  # fmt: skip
            anova.append({"group": str(name), "note": note})
            continue
        try:
            result = stats.rm_anova(cell, value, "condition", subject, drop_incomplete=True)
        except ValueError as exc:
            anova.append({"group": str(name), "note": str(exc)})
            continue
        fields = asdict(result)
        fields["dropped"] = list(fields["dropped"])
        anova.append({"group": str(name), **fields, "apa": stats.apa(result),
                      "warning": stats.small_sample(result), "note": None})  # fmt: skip
        complete = cell[~cell[subject].astype(str).isin(result.dropped)]
        df = complete[subject].nunique() - 1  # each post hoc t pairs every complete subject
        warning = (f"only {df} degrees of freedom (below {stats.SMALL_DF}): too few to trust "
                   "this p") if df < stats.SMALL_DF else None  # fmt: skip
        for c in stats.pairwise(complete, value, "condition", subject, "t", "holm"):
            posthoc.append({"group": str(name), **asdict(c), "df": df, "warning": warning})
    return anova, posthoc, bars


LEFT_OUT_FIRST = ("excluded", "withdrawn", "timed-out", "in-progress")


def sample(
    trials: pd.DataFrame, include_incomplete: bool = False
) -> tuple[pd.DataFrame, dict[str, Any]]:
    """The trials analysed, and who was left out and why.

    Excluded participants are always left out. Without ``include_incomplete`` so is
    everyone whose ``status`` (the long export's) is not ``completed``; a frame without
    a status column (a simulation, a synthetic frame) is taken as all completers. The
    reasons count participants: ``excluded`` first (whatever their status), then each
    status (``status unknown`` where an export left it empty).
    """
    people = trials.groupby("participant", sort=True).first()
    excluded = people["excluded"].fillna(0).astype(int) == 1
    if "status" in people:
        status = people["status"].astype("string").fillna("status unknown")
    else:
        status = pd.Series("completed", index=people.index, dtype="string")
    reason = status.where(~excluded, "excluded")
    leave = excluded if include_incomplete else reason != "completed"
    counts = reason[leave].value_counts()
    order = [r for r in LEFT_OUT_FIRST if r in counts.index]
    order += sorted(r for r in counts.index if r not in LEFT_OUT_FIRST)
    included_incomplete = reason[~leave & (reason != "completed")].value_counts()
    keep = trials[~trials["participant"].isin(people.index[leave])]
    return keep, {
        "completers_only": not include_incomplete,
        "participants": int((~leave).sum()),
        "left_out": int(leave.sum()),
        "left_out_by_reason": {str(r): int(counts[r]) for r in order},
        "incomplete_included": {str(k): int(v) for k, v in sorted(included_incomplete.items())},
    }


def _online(data: pd.DataFrame) -> pd.Series:
    """Which trials are online choices (pass % is their measure; else lane progress)."""
    if "kind" in data:
        return data["kind"].astype("string").eq("online").fillna(False).astype(bool)
    if "choice" in data:
        return data["choice"].notna()
    return pd.Series(False, index=data.index)


def measure_of(data: pd.DataFrame) -> tuple[pd.DataFrame, str, str]:
    """(trials, column, label) of the between-subject measure: each participant's pass %
    over the online trials where there are any, else their lane progress."""
    online = _online(data)
    if online.any():
        rows = data[online]
        return rows.assign(pass_pct=100.0 * rows["passed"].astype(float)), "pass_pct", "pass %"
    return data, "lane_progress_m", "lane progress (m)"


def is_between(data: pd.DataFrame) -> bool:
    """Two or more robot conditions, each participant meeting exactly one."""
    return (
        bool(len(data))
        and data["condition"].nunique() > 1
        and int(data.groupby("participant")["condition"].nunique().max()) == 1
    )


def _groups(data: pd.DataFrame) -> list[tuple[str, pd.DataFrame, bool]]:
    """(setting name, its trials, pooled?) per setting and, with several, all of them."""
    out = [(str(s), rows, False) for s, rows in data.groupby("setting", sort=True)]
    if len(out) > 1:
        out.append((POOLED, data, True))
    return out


def between_subjects(data: pd.DataFrame) -> list[dict[str, Any]]:
    """Mann-Whitney U and Welch's t of each participant's measure between every two robot
    conditions, per setting and pooled (a participant's mean over all their trials).

    With more than two conditions ``pvalue_holm`` adjusts each test's p over the pairs
    within a setting. Empty unless the conditions are between-subject (``is_between``).
    """
    if not is_between(data):
        return []
    frame, value, label = measure_of(data)
    rows: list[dict[str, Any]] = []
    for setting, own, _ in _groups(frame):
        per = own.groupby(["condition", "participant"], sort=True)[value].mean()
        names = sorted(map(str, per.index.get_level_values(0).unique()))
        block: list[dict[str, Any]] = []
        for a, b in itertools.combinations(names, 2):
            x, y = per.loc[a].to_numpy(), per.loc[b].to_numpy()
            for test, run in (("mann_whitney", stats.mann_whitney), ("welch_t", stats.welch_t)):
                fields, note = _safe(run, x, y)
                if "ci95" in fields:
                    fields["ci_low"], fields["ci_high"] = fields.pop("ci95")
                block.append({
                    "setting": setting, "test": test, "measure": label, "a": a, "b": b,
                    "n_a": len(x), "n_b": len(y),
                    "a_mean": float(x.mean()) if len(x) else None,
                    "b_mean": float(y.mean()) if len(y) else None,
                    **fields, "note": note,
                })  # fmt: skip
        if len(names) > 2:
            for test in ("mann_whitney", "welch_t"):
                tested = [r for r in block if r["test"] == test and r.get("pvalue") is not None]
                adjusted = stats.adjust([r["pvalue"] for r in tested], "holm")
                for r, q in zip(tested, adjusted, strict=True):
                    r["pvalue_holm"] = float(q)
        rows.extend(block)
    return rows


def between_bars(data: pd.DataFrame) -> list[dict[str, Any]]:
    """Mean and standard error of the between-subject measure per setting (and pooled) and
    robot, over participants (``figures.bars`` rows)."""
    if not is_between(data):
        return []
    frame, value, _ = measure_of(data)
    rows = []
    for setting, own, _ in _groups(frame):
        per = own.groupby(["condition", "participant"], sort=True)[value].mean()
        for condition, values in per.groupby(level=0, sort=True):
            n = len(values)
            rows.append({
                "group": setting, "condition": str(condition), "n": n,
                "mean": float(values.mean()),
                "se": float(values.std(ddof=1) / np.sqrt(n)) if n > 1 else None,
            })  # fmt: skip
    return rows


def mixed(data: pd.DataFrame) -> list[dict[str, Any]]:
    """Mixed ANOVA of the between-subject measure by interaction number: robot between,
    interaction within; per setting and pooled (a participant's mean over the settings at
    each interaction number). Three rows per setting (robot, interaction, robot x
    interaction), or one row with the reason the design does not allow it."""
    if not is_between(data):
        return []
    frame, value, label = measure_of(data)
    rows: list[dict[str, Any]] = []
    for setting, own, _ in _groups(frame):
        cell = (
            own.groupby(["participant", "condition", "interaction"], sort=True)[value]
            .mean()
            .reset_index()
        )
        base = {"group": setting, "measure": label}
        try:
            result = stats.mixed_anova(
                cell, value, "condition", "interaction", "participant", drop_incomplete=True
            )
        except ValueError as exc:
            rows.append({**base, "note": str(exc)})
            continue
        for e in result.effects:
            source = {"condition": "robot", "interaction": "interaction"}.get(
                e.source, "robot x interaction"
            )
            rows.append({
                **base, **asdict(e), "source": source, "apa": stats.apa(e),
                "n": result.n, "levels": result.levels, "dropped": list(result.dropped),
                "warning": stats.small_sample(e), "note": None,
            })  # fmt: skip
    return rows


WARNED = (
    "wilcoxon_first_last", "paired_t_first_last", "between_subjects", "mixed_anova", "anova",
    "posthoc",
)  # fmt: skip


def warnings_of(results: dict[str, Any]) -> list[dict[str, Any]]:
    """Every test's small-sample warning, with where it is: the CLI prints these."""
    out = []
    tables = [(name, results.get(name, [])) for name in WARNED]
    tables += [(f"drone_{k}", v) for k, v in (results.get("drone") or {}).items()]
    for name, rows in tables:
        for r in rows:
            if r.get("warning"):
                where = " / ".join(
                    str(r[k]) for k in ("condition", "setting", "group", "source", "test", "a", "b")
                    if r.get(k) is not None
                )  # fmt: skip
                out.append({"table": name, "where": where, "test": r.get("apa"),
                            "warning": r["warning"]})  # fmt: skip
    return out


def analyze(
    trials: pd.DataFrame,
    group: str | None = None,
    subject: str = "participant",
    include_incomplete: bool = False,
) -> dict[str, Any]:
    """Every analysis the data supports, as JSON-ready results (see the module docstring).

    ``group`` names a column to analyse separately; ``"human"`` is derived from
    simulated participants' ids (``sim:<type>``) when the data has no such column.
    ``include_incomplete`` keeps participants who did not complete (``sample``).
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
    data, who = sample(trials, include_incomplete)
    incomplete = int((data["complete"] == 0).sum()) if "complete" in data else 0
    if "complete" in data:
        data = data[data["complete"] != 0]
    within = bool(len(data)) and data.groupby("participant")["condition"].nunique().max() > 1
    pass_curves = pass_by_interaction(data, pooled=True)
    progress = by_interaction(data, "lane_progress_m", pooled=True)
    anova, posthoc, bars = across_conditions(data, group=group, subject=subject)
    results = {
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
        "sample": who,
        "pass_by_interaction": records(pass_curves),
        "progress_by_interaction": records(progress),
        "wilcoxon_first_last": first_vs_last(data, "passed", "wilcoxon"),
        "paired_t_first_last": first_vs_last(data, "lane_progress_m", "t"),
        "between_subjects": between_subjects(data),
        "between_by_condition": between_bars(data),
        "mixed_anova": mixed(data),
        "anova": anova,
        "posthoc": posthoc,
        "progress_by_condition": bars,
        "drone": drone(data),
    }
    results["warnings"] = warnings_of(results)
    return results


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
