"""The simulation experiment's results (section 5, Figure 4): tables, tests and figures.

Per robot x human pair the mean and standard error of lane progress; per
human type a repeated-measures ANOVA across the robots, blocked by
interaction number (every pair's interaction ``i`` starts from the same
state), with Holm-corrected paired t post hoc tests; and the long-term
effect on adaptive humans: lane progress against the Stackelberg robot in
the first vs the last 10 interactions (paired by position).

A human type drawn from a population runs as several people (``<type>#<i>``,
``humans.experiment.people_of``); its interaction ``i`` is then the mean over
its people (``by_type``), so the type is analysed as one simulated human
whose every interaction is an average, and ``people`` says how many.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict
from html import escape
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from analysis import stats
from analysis.figures import (
    bars,
    colors,
    composed,
    legend,
    line_panel,
    trajectories,
    trajectory_svg,
)
from analysis.report import json_ready

ADAPTIVE = ("memory", "belief", "outcome-learner", "threshold-learner")
# results.json kept the names the paper prints (t, F, p) when the statistics
# took scipy's (statistic, pvalue): its fields are a published contract that
# readers' scripts and the sweep rely on, so they are mapped here, explicitly.
_PRINTED = {
    "pvalue": "p", "pvalue_gg": "p_gg", "pvalue_hf": "p_hf", "mauchly_pvalue": "mauchly_p",
    "pvalue_adj": "p_adj",
}  # fmt: skip
BLOCK = 10  # first vs last BLOCK interactions; curves average blocks of interactions / BLOCK


def frame(records: list[Any]) -> pd.DataFrame:
    """One row per interaction from ``server.humans.experiment.Interaction`` records."""
    return pd.DataFrame(
        [
            {
                "setting": x.setting,
                "robot": x.robot,
                "human": x.human,
                "interaction": x.number,
                "lane_progress_m": x.metrics["lane_progress_m"],
                "lane_progress_px": x.metrics["lane_progress_px"],
                "robot_reversed_s": x.metrics["robot_reversed_s"],
                "collision": int(x.metrics["collision"]),
                "first": x.metrics["first"],
                "human_first": float(x.metrics["first"] == "human"),
            }
            for x in records
        ]
    )


def by_type(data: pd.DataFrame) -> pd.DataFrame:
    """Each population type's people averaged per robot and interaction (one row each, with
    ``people`` their number; collisions summed); other humans as they are (``people`` 1)."""
    kind = data["human"].str.partition("#")[0]
    if (kind == data["human"]).all():
        return data.assign(people=1)
    keys = ["setting", "robot", "human", "interaction"]
    merged = data.assign(human=kind).groupby(keys, sort=False)
    out = merged.agg(
        lane_progress_m=("lane_progress_m", "mean"), lane_progress_px=("lane_progress_px", "mean"),
        robot_reversed_s=("robot_reversed_s", "mean"), collision=("collision", "sum"),
        human_first=("human_first", "mean"), people=("lane_progress_m", "size"),
    ).reset_index()  # fmt: skip
    out["first"] = np.where(out["human_first"] >= 0.5, "human", "robot")
    return out


def _paired(first: Any, last: Any) -> dict[str, Any]:
    """A paired t-test's fields, or the reason it cannot be run."""
    try:
        return {**_fields(stats.paired_t(first, last)), "note": None}
    except ValueError as exc:
        return {"note": str(exc)}


def long_term(data: pd.DataFrame, interactions: int) -> list[dict[str, Any]]:
    """Lane progress over the first vs the last ``k`` interactions of every pair (paired t).

    Learning to pass the robot raises it: ``last_mean > first_mean`` is decay of influence.
    Beside the paper's test, the least-squares slope of lane progress over every
    interaction (m per interaction) and its p: a trend, not only two blocks.
    """
    k = min(BLOCK, interactions // 2)
    if k < 2:
        return []
    rows = []
    for (h, r), own in data.groupby(["human", "robot"], sort=False):
        own = own.sort_values("interaction")
        progress = own.lane_progress_m.to_numpy()
        first, last = progress[:k], progress[-k:]
        rows.append(
            {
                "human": h, "robot": r, "k": k, "first_mean": float(first.mean()),
                "last_mean": float(last.mean()), **_paired(first, last),
                **_trend(own.interaction.to_numpy(), progress),
            }
        )  # fmt: skip
    return rows


def _trend(x: np.ndarray, y: np.ndarray) -> dict[str, float | None]:
    try:
        fit = stats.trend(x, y)
    except ValueError:
        return {"slope_m_per_interaction": None, "slope_p": None}
    return {"slope_m_per_interaction": fit.slope, "slope_p": fit.pvalue}


def reverse_time(data: pd.DataFrame, humans: list[str]) -> list[dict[str, Any]]:
    """Per human: the robot's reverse time, Stackelberg vs Belief Entropy, matched by
    interaction (paired t; the paper's section 6 claim is Stackelberg > Belief Entropy)."""
    rows = []
    for h in humans:
        own = data[data.human == h]
        by = {
            r: g.sort_values("interaction").robot_reversed_s.to_numpy()
            for r, g in own.groupby("robot")
        }
        if "stackelberg" not in by or "belief-entropy" not in by:
            continue
        s, b = by["stackelberg"], by["belief-entropy"]
        rows.append(
            {
                "human": h, "stackelberg_mean": float(s.mean()),
                "belief_entropy_mean": float(b.mean()), **_paired(s, b),
            }
        )  # fmt: skip
    return rows


def _on_foot(setting: str) -> bool:
    from server.sim import scenarios

    return scenarios.get(setting).human.kind != "car"


def _se(values: pd.Series) -> float | None:
    return float(values.std(ddof=1) / math.sqrt(len(values))) if len(values) > 1 else None


def _fields(result: Any) -> dict[str, Any]:
    """A test's fields under results.json's printed names (see ``_PRINTED``)."""
    out = {_PRINTED.get(k, k): v for k, v in asdict(result).items()}
    if "statistic" in out and not isinstance(result, stats.Comparison):
        out["F" if isinstance(result, stats.RMAnova) else "t"] = out.pop("statistic")
    out.pop("dropped", None)
    if "ci95" in out:
        out["ci_low"], out["ci_high"] = out.pop("ci95")
    if not isinstance(result, stats.Comparison):
        out["apa"] = stats.apa(result)
    return out


def summarize(
    data: pd.DataFrame,
    robots: list[str],
    humans: list[str],
    seed: int,
    interactions: int,
    wall_s: float,
    setting: str = "highway",
) -> dict[str, Any]:
    pairs, anova, posthoc, verdicts = [], [], [], []
    data = by_type(data)
    for h in humans:
        for r in robots:
            own = data[(data.human == h) & (data.robot == r)]
            pairs.append(
                {
                    "robot": r,
                    "human": h,
                    "n": len(own),
                    "lane_progress_m_mean": float(own.lane_progress_m.mean()),
                    "lane_progress_m_se": _se(own.lane_progress_m),
                    "lane_progress_px_mean": float(own.lane_progress_px.mean()),
                    "lane_progress_px_se": _se(own.lane_progress_px),
                    "collisions": int(own.collision.sum()),
                    "people": int(own.people.max()) if len(own) else 0,
                    "human_first_share": float(own.human_first.mean()),
                    "robot_reversed_s_mean": float(own.robot_reversed_s.mean()),
                }
            )
        of_h = data[data.human == h]
        if len(robots) < 2:
            continue
        try:
            result = stats.rm_anova(of_h, "lane_progress_m", "robot", "interaction")
        except ValueError as exc:
            anova.append({"human": h, "note": str(exc)})
            continue
        anova.append({"human": h, **_fields(result), "note": None})
        comparisons = stats.pairwise(of_h, "lane_progress_m", "robot", "interaction", "t", "holm")
        posthoc += [{"human": h, **_fields(c)} for c in comparisons]
        if "belief-entropy" in robots:
            means = {p["robot"]: p["lane_progress_m_mean"] for p in pairs if p["human"] == h}
            for other in ("stackelberg", "noise"):
                if other not in robots:
                    continue
                c = next(c for c in comparisons if {c.a, c.b} == {"belief-entropy", other})
                lower = means["belief-entropy"] < means[other]
                verdicts.append(
                    {
                        "human": h,
                        "than": other,
                        "belief_entropy_lower": bool(lower),
                        "p_adj": c.pvalue_adj,
                        "significantly_lower": bool(lower and c.pvalue_adj < 0.05),
                    }
                )
    size = max(1, round(interactions / BLOCK))
    block = data.assign(block=(data.interaction - 1) // size)
    by_block = (
        block.groupby(["human", "robot", "block"])["lane_progress_m"]
        .agg(["count", "mean", "std"])
        .reset_index()
    )
    curves = [
        {
            "human": r.human,
            "condition": r.robot,
            "interaction": int(r.block * size + 1),
            "n": int(r["count"]),
            "mean": float(r["mean"]),
            "se": float(r["std"] / math.sqrt(r["count"])) if r["count"] > 1 else None,
        }
        for _, r in by_block.iterrows()
    ]
    return {
        "setting": setting,
        "pairs": pairs,
        "anova": anova,
        "posthoc": posthoc,
        "belief_entropy": verdicts,
        "long_term": long_term(data, interactions),
        # The drone study's measure, where the person is on foot (a setting's data, not its name).
        "reverse_time": reverse_time(data, humans) if _on_foot(setting) else [],
        "block": size,
        "progress_by_block": curves,
        "robots": robots,
        "humans": humans,
        "seed": seed,
        "interactions": interactions,
        "wall_s": round(wall_s, 1),
    }


def example_paths(records: list[Any], robots: list[str], humans: list[str]) -> list[dict]:
    """The last interaction with one human type, for a Stackelberg and a Belief Entropy robot."""
    from server.sim import scenarios

    shown = [r for r in ("stackelberg", "belief-entropy") if r in robots] or robots[:2]
    human = "bc-last4" if "bc-last4" in humans else humans[0]
    # A population type is shown by its first person.
    shown_as = human if any(x.human == human for x in records) else f"{human}#0"
    last = max(x.number for x in records)
    sc = scenarios.get(records[0].setting).to_dict() if records else {}
    return [
        {
            "condition": x.robot,
            "label": f"with {human}, interaction {x.number}",
            "scenario": sc,
            "states": [[a[:2] for a in s] for s in x.states],
        }
        for x in records
        if x.human == shown_as and x.robot in shown and x.number == last
    ]


def _figure4_parts(results: dict[str, Any], examples: list[dict]) -> tuple[str, str, str]:
    """The bars (SVG), the example paths (HTML figures) and the colour key (HTML)."""
    palette = colors(results["robots"])
    rows = [
        {
            "group": p["human"],
            "condition": p["robot"],
            "n": p["n"],
            "mean": p["lane_progress_m_mean"],
            "se": p["lane_progress_m_se"],
        }
        for p in results["pairs"]
    ]
    marks = [
        {"group": c["human"], "a": c["a"], "b": c["b"], "pvalue_adj": c["p_adj"]}
        for c in results["posthoc"]
    ]
    return bars(rows, marks, palette), trajectories(examples, palette), legend(palette)


def write(results: dict[str, Any], records: list[Any], out: Path) -> dict[str, Path]:
    """results.json, figure4.svg, progress.svg parts in report.html, and CSV tables."""
    out.mkdir(parents=True, exist_ok=True)
    results = json_ready(results)
    paths = {
        "results": out / "results.json",
        "report": out / "report.html",
        "figure4": out / "figure4.svg",
    }
    paths["results"].write_text(json.dumps(results, indent=2) + "\n", encoding="utf-8")
    examples = example_paths(records, results["robots"], results["humans"])
    bar_svg, paths_svg, key = _figure4_parts(results, examples)
    drawn = [trajectory_svg(ex, colors(results["robots"]))[0] for ex in examples]
    human = examples[0]["label"].split(",")[0].removeprefix("with ") if examples else ""
    paths["figure4"].write_text(
        composed(
            [*drawn, bar_svg],
            [ex["condition"] for ex in examples] + ["average lane progress per human type"],
            colors(results["robots"]),
            f"Robots x simulated humans: example interactions (last, with {human}) and lane "
            "progress (* Holm p < .05)",
        ),
        encoding="utf-8",
    )
    palette = colors(results["robots"])
    panel_list = [
        line_panel(
            [r for r in results["progress_by_block"] if r["human"] == h],
            "mean",
            "se",
            h,
            "lane progress (m)",
            palette,
            key=f"progress-{h}",
        )
        for h in results["humans"]
    ]
    panels = "".join(panel_list)
    paths["progress"] = out / "progress.svg"
    paths["progress"].write_text(
        composed(
            panel_list,
            (),
            palette,
            f"Lane progress by interaction (blocks of {results['block']}, mean ±1 SE), per human",
        ),
        encoding="utf-8",
    )
    for name in ("pairs", "anova", "posthoc", "long_term", "belief_entropy"):
        paths[name] = out / f"{name}.csv"
        pd.DataFrame(results[name]).to_csv(paths[name], index=False)
    frame(records).to_csv(out / "interactions.csv", index=False)
    rows = "".join(
        f"<tr><td>{escape(p['human'])}</td><td>{escape(p['robot'])}</td>"
        f"<td class='num'>{p['lane_progress_m_mean']:.2f}</td>"
        f"<td class='num'>{(p['lane_progress_m_se'] or 0):.2f}</td>"
        f"<td class='num'>{p['lane_progress_px_mean']:.0f}</td></tr>"
        for p in results["pairs"]
    )
    tests = "".join(
        f"<li>{escape(a['human'])}: {escape(a.get('apa') or a['note'])}</li>"
        for a in results["anova"]
    )
    lasting = "".join(
        f"<li>{escape(x['human'])} with the {escape(x['robot'])} robot: first {x['k']} "
        f"{x['first_mean']:.1f} m, last {x['k']} {x['last_mean']:.1f} m; "
        f"{escape(x.get('apa') or x['note'])}</li>"
        for x in results["long_term"]
    )
    paths["report"].write_text(
        f"""<!doctype html><html lang="en"><head><meta charset="utf-8">
<title>Simulation: robots x simulated humans</title><style>
body {{ font-family: system-ui, sans-serif; max-width: 1200px; margin: 2rem auto; padding: 0 1rem;
       color: #1d232b; }}
.row {{ display: grid; grid-template-columns: repeat(auto-fit, minmax(240px, 1fr)); gap: .75rem; }}
.fig4 {{ display: grid; grid-template-columns: minmax(0, 1fr) minmax(0, 2fr); gap: 1rem; }}
.examples {{ display: flex; gap: .5rem; }} .example {{ margin: 0; max-width: 160px; }}
svg {{ width: 100%; height: auto; }} .bars {{ max-width: 760px; }}
.swatch {{ display: inline-block; width: .9em; height: .9em; margin-right: .3em; }}
.legend {{ display: flex; gap: 1rem; }} td.num {{ text-align: right; }}
table {{ border-collapse: collapse; }} td, th {{ padding: .25rem .6rem;
  border-bottom: 1px solid #d5d9de; }}
</style></head><body>
<h1>Robots x simulated humans, {results["interactions"]} interactions (seed {results["seed"]})</h1>
<p>Highway; lane progress of the human car per interaction. Ran in {results["wall_s"]} s.</p>
<h2>Figure 4 layout</h2>{key}
<div class="fig4"><div class="examples">{paths_svg}</div><div>{bar_svg}</div></div>
<p>Bars: mean ± 1 SE over the interactions; * Holm-corrected paired t-test p &lt; .05.</p>
<h2>Lane progress by interaction (blocks of {results["block"]})</h2><div class="row">{panels}</div>
<h2>Repeated-measures ANOVA across robots, per human type</h2><ul>{tests}</ul>
<h2>Long-term effect on adaptive humans (paired t, first vs last interactions)</h2>
<ul>{lasting}</ul>
<h2>Mean lane progress</h2><table><tr><th>human</th><th>robot</th><th>m</th><th>SE</th>
<th>px</th></tr>{rows}</table></body></html>
""",
        encoding="utf-8",
    )
    return paths
