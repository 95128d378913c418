"""``influence analyze``'s outputs: report.html (figures as SVG), results.json and CSV tables."""

from __future__ import annotations

import json
import math
from html import escape
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from analysis.figures import bars, colors, figure2, figure4, legend

TABLES = (
    "pass_by_interaction",
    "progress_by_interaction",
    "wilcoxon_first_last",
    "paired_t_first_last",
    "between_subjects",
    "between_by_condition",
    "mixed_anova",
    "anova",
    "posthoc",
    "progress_by_condition",
)

STYLE = """
body { font-family: system-ui, sans-serif; color: #1d232b; margin: 2rem auto; max-width: 1200px;
       padding: 0 1rem; line-height: 1.45; }
h1 { font-size: 1.6rem; } h2 { margin-top: 2rem; font-size: 1.25rem; }
.row { display: grid; grid-template-columns: repeat(auto-fit, minmax(240px, 1fr)); gap: 0.75rem; }
.row svg { width: 100%; height: auto; background: #fff; border: 1px solid #d5d9de;
           border-radius: 8px; }
.fig4 { grid-template-columns: minmax(0, 1fr) minmax(0, 1.4fr); align-items: start; }
.fig4 svg.bars { max-width: 640px; }
.examples { display: flex; gap: 0.5rem; flex-wrap: wrap; }
.example { margin: 0; flex: 1 1 90px; max-width: 160px; }
.example svg { border-radius: 6px; border: 0; }
.example figcaption { font-size: 0.8rem; color: #5a6472; }
.legend { display: flex; gap: 1rem; flex-wrap: wrap; }
.swatch { display: inline-block; width: 0.9em; height: 0.9em; border-radius: 3px;
          margin-right: 0.35em; vertical-align: -0.1em; }
table { border-collapse: collapse; width: 100%; font-size: 0.9rem; margin: 0.5rem 0 1rem; }
th, td { padding: 0.3rem 0.5rem; border-bottom: 1px solid #d5d9de; text-align: left; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
.muted { color: #5a6472; }
td.warn { color: #8a3b00; font-size: 0.85rem; }
td.warn:not(:empty)::before { content: "\\26a0\\fe0e  "; }
.callout { border-left: 4px solid #c77700; background: #fff6e5; padding: 0.5rem 0.9rem;
           border-radius: 4px; }
.callout h2 { margin: 0.2rem 0 0.3rem; font-size: 1.05rem; }
.callout ul { margin: 0.2rem 0; padding-left: 1.2rem; }
.between { max-width: 560px; }
.between svg { width: 100%; height: auto; background: #fff; border: 1px solid #d5d9de;
               border-radius: 8px; }
"""


def json_ready(value: Any) -> Any:
    """Results as strict JSON: numpy scalars as Python numbers, NaN and infinities as null."""
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: json_ready(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_ready(v) for v in value]
    return value


def _fmt(value: Any) -> str:
    if value is None:
        return "\u2013"  # an en dash
    if isinstance(value, float):
        return f"{value:.3g}" if abs(value) < 0.001 and value != 0 else f"{value:.3f}"
    return str(value)


def _cell(row: dict[str, Any], key: str) -> str:
    value = row.get(key)
    if key == "warning":  # empty, or the reason not to read the test at face value
        return f'<td class="warn">{escape(value or "")}</td>'
    if key.startswith("p") and "value" in key and isinstance(value, float) and value < 0.001:
        return '<td class="num">&lt; .001</td>'  # a p, as the test column prints it
    kind = "num" if isinstance(value, int | float) else ""
    return f'<td class="{kind}">{escape(_fmt(value))}</td>'


def _table(rows: list[dict[str, Any]], columns: list[tuple[str, str]], caption: str) -> str:
    if not rows:
        return f'<p class="muted">{escape(caption)}: nothing the data can support.</p>'
    head = "".join(f"<th>{escape(label)}</th>" for _, label in columns)
    body = "".join("<tr>" + "".join(_cell(r, k) for k, _ in columns) + "</tr>" for r in rows)
    return f"<table><caption>{escape(caption)}</caption><tr>{head}</tr>{body}</table>"


def left_out_text(sample: dict[str, Any]) -> str:
    """Who was left out of the analysis and why, in words (the report and the CLI say it)."""
    reasons = sample.get("left_out_by_reason") or {}
    why = ", ".join(f"{n} {reason}" for reason, n in reasons.items())
    if sample.get("completers_only", True):
        text = "completers only"
        text += f"; left out {sample['left_out']}: {why}" if reasons else "; nobody left out"
        return text
    text = "everyone not excluded, completed or not (--include-incomplete)"
    kept = sample.get("incomplete_included") or {}
    if kept:
        text += "; of them did not complete: " + ", ".join(f"{n} {r}" for r, n in kept.items())
    if reasons:
        text += f"; left out {sample['left_out']}: {why}"
    return text


def _warnings(results: dict[str, Any]) -> str:
    found = results.get("warnings") or []
    if not found:
        return ""
    items = "".join(
        f"<li><b>{escape(w['where'])}</b> ({escape(w['test'] or '')}): {escape(w['warning'])}</li>"
        for w in found
    )
    return (
        '<section class="callout" id="warnings" aria-labelledby="warnings-h">'
        f'<h2 id="warnings-h">{len(found)} test{"s" if len(found) != 1 else ""} too small to '
        f"read at face value</h2><ul>{items}</ul></section>"
    )


MIXED = "robot between, interaction within"


def _between(results: dict[str, Any]) -> str:
    rows = results.get("between_subjects") or []
    mixed = results.get("mixed_anova") or []
    if not rows and not mixed:
        return ""
    measure = rows[0]["measure"] if rows else mixed[0].get("measure", "")
    many = any("pvalue_holm" in r for r in rows)
    cols = [
        ("setting", "setting"),
        ("a", "robot a"),
        ("b", "robot b"),
        ("n_a", "n a"),
        ("n_b", "n b"),
        ("a_mean", f"a: {measure}"),
        ("b_mean", f"b: {measure}"),
        ("apa", "test"),
        ("pvalue_asymptotic", "p (asymptotic)"),
        ("r", "r"),
        *([("pvalue_holm", "p (Holm)")] if many else []),
        ("warning", "warning"),
        ("note", "note"),
    ]
    welch = [c for c in cols if c[0] not in ("pvalue_asymptotic", "r")]
    welch.insert(welch.index(("apa", "test")) + 1, ("d", "Cohen's d"))
    mw = [r for r in rows if r["test"] == "mann_whitney"]
    wt = [r for r in rows if r["test"] == "welch_t"]
    an = [
        ("group", "setting"),
        ("source", "effect"),
        ("apa", "test"),
        ("partial_eta_sq", "partial η²"),
        ("gg_epsilon", "GG ε"),
        ("pvalue_gg", "p (GG)"),
        ("n", "participants"),
        ("warning", "warning"),
        ("note", "note"),
    ]
    conditions = sorted({r["condition"] for r in results.get("between_by_condition", [])})
    marks = [
        {"group": r["setting"], "a": r["a"], "b": r["b"],
         "pvalue_adj": r.get("pvalue_holm", r["pvalue"])}
        for r in mw if r.get("pvalue") is not None
    ]  # fmt: skip
    figure = bars(
        results.get("between_by_condition", []), marks, colors(conditions),
        ylabel=f"average {measure}", measure=measure.split(" (")[0],
    )  # fmt: skip
    return (
        '<h2 id="between">Between robots (each participant met one robot)</h2>'
        f'<p class="muted">Each participant\'s {escape(measure)} over their trials (per setting,'
        " and over all settings), compared between the robots; * marks a pair whose "
        "Mann-Whitney p is below .05" + (" after Holm's correction" if many else "") + ". "
        "Its Z is SPSS's, from the smaller U (so never above 0).</p>"
        + legend(colors(conditions))
        + f'<div class="between">{figure}</div>'
        + _table(mw, cols, "Mann-Whitney U test between robots")
        + _table(wt, welch, "Welch's t-test between robots")
        + _table(mixed, an, f"Mixed ANOVA of {measure} by interaction ({MIXED})")
    )


def _drone(results: dict[str, Any]) -> str:
    d = results.get("drone") or {}
    if not d.get("robots") and not d.get("first_last"):
        return ""
    robots = [
        ("a", "robot a"),
        ("b", "robot b"),
        ("pairs", "participants"),
        ("a_mean", "a (s)"),
        ("b_mean", "b (s)"),
        ("apa", "test"),
        ("note", "note"),
    ]
    halves = [
        ("condition", "robot"),
        ("k", "interactions"),
        ("pairs", "participants"),
        ("first_mean", "first (s)"),
        ("last_mean", "last (s)"),
        ("apa", "test"),
        ("note", "note"),
    ]
    return (
        "<h2>Drone crossing: time the drone reversed</h2>"
        + _table(d["robots"], robots, "Paired t-test of mean reverse time between robots")
        + _table(
            d.get("robots_by_interaction", []),
            robots,
            "The same, matched by participant and interaction (as the paper pools them)",
        )
        + _table(d["first_last"], halves, "Paired t-test, first vs last interactions")
    )


def _within(results: dict[str, Any], an: list[tuple[str, str]], ph: list[tuple[str, str]]) -> str:
    """The repeated-measures comparison of the robots, or a pointer where they were met by
    different participants (its rows would only repeat why)."""
    if results.get("between_subjects") and not any(r.get("apa") for r in results["anova"]):
        return ""
    return (
        "<h2>Across robot conditions (each participant met every robot)</h2>"
        + _table(results["anova"], an, "Repeated-measures ANOVA of mean lane progress")
        + _table(results["posthoc"], ph, "Post hoc paired t-tests")
    )


def html(
    results: dict[str, Any],
    title: str,
    titles: dict[str, str],
    examples: list[dict[str, Any]] | None = None,
) -> str:
    s = results["summary"]
    lines = [
        f"{s['participants']} participants, {s['trials']} trials "
        f"({left_out_text(results.get('sample') or {})})",
        f"robot conditions: {', '.join(s['conditions'])} ({s['design']}-subject)",
        f"settings: {', '.join(s['settings'])}",
    ]
    wil = [
        ("condition", "condition"),
        ("setting", "setting"),
        ("pairs", "pairs"),
        ("first_mean", "pass, first"),
        ("last_mean", "pass, last"),
        ("apa", "test"),
        ("pvalue_asymptotic", "p (asymptotic)"),
        ("r", "r"),
        ("direction", "direction"),
        ("warning", "warning"),
        ("note", "note"),
    ]
    tt = [
        ("condition", "condition"),
        ("setting", "setting"),
        ("pairs", "pairs"),
        ("first_mean", "first (m)"),
        ("last_mean", "last (m)"),
        ("apa", "test"),
        ("ci_low", "95% CI low"),
        ("ci_high", "95% CI high"),
        ("dz", "d_z"),
        ("warning", "warning"),
        ("note", "note"),
    ]
    an = [
        ("group", "group"),
        ("apa", "test"),
        ("partial_eta_sq", "partial η²"),
        ("gg_epsilon", "GG ε"),
        ("pvalue_gg", "p (GG)"),
        ("mauchly_pvalue", "Mauchly p"),
        ("n", "n"),
        ("warning", "warning"),
        ("note", "note"),
    ]
    ph = [
        ("group", "group"),
        ("a", "a"),
        ("b", "b"),
        ("statistic", "t"),
        ("pvalue", "p"),
        ("pvalue_adj", "p (Holm)"),
        ("warning", "warning"),
    ]
    return f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>{escape(title)}</title><style>{STYLE}</style></head>
<body>
<h1>{escape(title)}</h1>
<ul>{"".join(f"<li>{escape(x)}</li>" for x in lines)}</ul>
{_warnings(results)}
<h2 id="figure-2">Influence over repeated interactions (Figure 2 layout)</h2>
<p class="muted">Top: share of participants who passed, by interaction number; bottom: the
human's lane progress. Right-most: the average across settings. Shaded: ±1 standard error.</p>
{figure2(results, titles)}
<h2 id="figure-4">Lane progress per robot (Figure 4 layout)</h2>
<p class="muted">Left: example interactions, the robot's path in its colour and the human's in
black. Right: average lane progress per participant, ±1 standard error; * marks a pair of robots
whose Holm-corrected paired t-test gives p &lt; .05.</p>
{figure4(results, examples or [])}
<h2>First vs last interaction</h2>
<p class="muted">The Wilcoxon's p is exact up to 50 non-zero pairs (marked "exact"); its Z and
"p (asymptotic)" are the normal approximation's, as SPSS prints them.</p>
{_table(results["wilcoxon_first_last"], wil, "Wilcoxon signed-rank test of passing, first vs last")}
{_table(results["paired_t_first_last"], tt, "Paired t-test of lane progress, first vs final")}
{_drone(results)}
{_between(results)}
{_within(results, an, ph)}
</body></html>
"""


def write(
    results: dict[str, Any],
    out: Path,
    title: str,
    titles: dict[str, str],
    examples: list[dict[str, Any]] | None = None,
) -> dict[str, Path]:
    """Write report.html, results.json and one CSV per table into ``out``; returns the paths."""
    out.mkdir(parents=True, exist_ok=True)
    results = json_ready(results)
    paths = {"report": out / "report.html", "results": out / "results.json"}
    paths["report"].write_text(html(results, title, titles, examples), encoding="utf-8")
    paths["results"].write_text(json.dumps(results, indent=2) + "\n", encoding="utf-8")
    for name in TABLES:
        paths[name] = out / f"{name}.csv"
        pd.DataFrame(results[name]).to_csv(paths[name], index=False)
    for part in ("robots", "robots_by_interaction", "first_last"):
        rows = results.get("drone", {}).get(part)
        if rows:
            paths[f"drone_{part}"] = out / f"drone_{part}.csv"
            pd.DataFrame(rows).to_csv(paths[f"drone_{part}"], index=False)
    return paths
