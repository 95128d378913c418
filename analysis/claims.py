"""The paper's claims beside ours: claims.json, claims.html, a CSV per experiment, figures.

For each claim of ``analysis.paper_claims`` and each simulated population
(the adaptive human types in sections 4 and 6, the five human types in
section 5), our statistic comes from the analysis a real study's data gets
(``analysis.paper`` for sections 4 and 6, ``analysis.simulation`` for
section 5) on the experiment's CSV. Each result names its inputs (the CSV,
the rows, the pairing), so anyone can recompute it from the CSV alone.

Statistics keep the paper's orientation: first minus last (a negative Z or t
means the measure rose), Stackelberg minus Belief Entropy for the drone's
reverse time. A direction is ``higher:last`` / ``higher:first`` or
``higher:<robot>``; significance is p < .05 (Holm-adjusted for the post hoc tests).
"""

from __future__ import annotations

import json
from dataclasses import asdict
from html import escape
from pathlib import Path
from typing import Any

import pandas as pd

from analysis import paper, power, simulation
from analysis.curves import POOLED, by_interaction, pass_by_interaction, records
from analysis.figures import _size, bars, colors, composed, legend, line_panel
from analysis.paper_claims import CLAIMS, Claim
from analysis.report import STYLE, json_ready

ALPHA = 0.05
CSV = {"online": "online.csv", "inperson": "inperson.csv", "grid": "grid.csv", "drone": "drone.csv"}
TITLES = {"highway": "Highway", "intersection": "Intersection", "roundabout": "Roundabout",
          POOLED: "Average across settings"}  # fmt: skip


def _first_last_direction(first: float | None, last: float | None) -> str | None:
    if first is None or last is None:
        return None
    return "higher:last" if last > first else "higher:first" if first > last else "none"


def _result(population: str, row: dict[str, Any], **extra: Any) -> dict[str, Any]:
    return {"population": population, **row, **extra}


def _agree(claim: Claim, ours: dict[str, Any], n_paper: int | None) -> dict[str, Any]:
    p = ours.get("pvalue")
    significant = None if p is None else bool(p < ALPHA)
    n = ours.get("n")
    ours["significant"] = significant
    ours["n_matches"] = n == n_paper
    if n_paper is not None and n != n_paper:
        ours["n_note"] = f"n = {n} here, {n_paper} in the paper"
    ours["agree"] = {
        "direction": None
        if claim.direction is None or ours.get("direction") is None
        else ours["direction"] == claim.direction,
        "significance": None if significant is None else significant == claim.significant,
    }
    return ours


def _first_vs_last(
    claim: Claim, data: pd.DataFrame, test: str, csv: str, stacked: bool
) -> list[dict[str, Any]]:
    """Per population: ``paper.first_vs_last`` of the claim's setting, or of every setting's
    pairs stacked (``stacked``: the in-person pooled t(29) counts driver x setting pairs)."""
    frame = data.assign(condition=data["population"])
    setting = claim.setting
    if stacked:
        frame = frame.assign(participant=frame["participant"].astype(str) + "/" + frame["setting"],
                             setting=POOLED)  # fmt: skip
    rows = {(r["condition"], r["setting"]): r
            for r in paper.first_vs_last(frame, claim.measure, test)}  # fmt: skip
    out = []
    for population in sorted(frame["population"].unique()):
        row = rows.get((population, setting), {})
        statistic = row.get("z") if test == "wilcoxon" else row.get("statistic")
        ours = {
            "statistic": statistic,
            "statistic_name": "Z" if test == "wilcoxon" else "t",
            "rank_sum": row.get("statistic") if test == "wilcoxon" else None,
            "df": row.get("df"),
            "pvalue": row.get("pvalue") if statistic is not None else None,
            # The Wilcoxon's p is exact up to 50 non-zero pairs (``paper.WILCOXON_METHOD``);
            # the paper's SPSS p is the asymptotic one beside it.
            "pvalue_asymptotic": row.get("pvalue_asymptotic") if statistic is not None else None,
            "p_method": row.get("method"),
            "warning": row.get("warning"),
            "n": row.get("pairs"),
            "n_nonzero": row.get("n") if test == "wilcoxon" else None,
            "first_mean": row.get("first_mean"),
            "last_mean": row.get("last_mean"),
            "direction": _first_last_direction(row.get("first_mean"), row.get("last_mean")),
            "apa": row.get("apa"),
            "note": row.get("note") if row else "no pairs",
            "inputs": {
                "csv": csv, "population": population, "measure": claim.measure,
                "settings": "all, each pair a participant x setting" if stacked
                else ("all, averaged per participant" if setting == POOLED else setting),
                "pairing": "first vs last interaction per participant",
                "x": "first", "y": "last",
            },
        }  # fmt: skip
        out.append(_agree(claim, _result(population, ours), claim.n))
    return out


def _grid(claim: Claim, summary: dict[str, Any]) -> list[dict[str, Any]]:
    means = {(p["human"], p["robot"]): p["lane_progress_m_mean"] for p in summary["pairs"]}
    out = []
    for human in summary["humans"]:
        base = {"inputs": {"csv": CSV["grid"], "population": human, "measure": claim.measure,
                           "subject": "interaction", "within": "robot"}}  # fmt: skip
        if claim.test == "rm_anova":
            row = next(a for a in summary["anova"] if a["human"] == human)
            ours = {
                "statistic": row.get("F"), "statistic_name": "F", "df": row.get("df1"),
                "df2": row.get("df2"), "pvalue": row.get("p"), "n": row.get("n"),
                "direction": None, "apa": row.get("apa"), "note": row.get("note"), **base,
            }  # fmt: skip
        else:
            other = claim.direction.removeprefix("higher:") if claim.direction else "stackelberg"
            c = next(
                (c for c in summary["posthoc"]
                 if c["human"] == human and {c["a"], c["b"]} == {"belief-entropy", other}),
                None,
            )  # fmt: skip
            be, them = means[(human, "belief-entropy")], means[(human, other)]
            sign = 1.0 if c is not None and c["a"] == other else -1.0
            ours = {
                "statistic": None if c is None else sign * c["statistic"],
                "statistic_name": "t", "df": summary["interactions"] - 1,
                "pvalue": None if c is None else c["p_adj"],
                "pvalue_unadjusted": None if c is None else c["p"],
                "n": summary["interactions"],
                "belief_entropy_mean": be, "other_mean": them,
                "direction": f"higher:{other}" if them > be
                else "higher:belief-entropy" if be > them else "none",
                "note": None if c is not None else "no post hoc test",
                "correction": "holm over the 6 pairs of robots",
                **base,
            }  # fmt: skip
            ours["inputs"] |= {"x": other, "y": "belief-entropy"}
        out.append(_agree(claim, _result(human, ours), claim.n))
    return out


DRONE_VARIANTS = {"belief-entropy": "", "belief-entropy-authors": " (authors' drone)"}


def _drone(claim: Claim, data: pd.DataFrame, crossings: int) -> list[dict[str, Any]]:
    """Per population and Belief Entropy drone (the text's eq. M4, the authors' switch): the
    same people met the Stackelberg drone and that one (``variant``)."""
    out = []
    k = min(8, crossings // 2)
    if "variant" not in data:
        data = data.assign(variant="belief-entropy")
    for (human, variant), own in data.groupby(["human", "variant"], sort=True):
        population = f"{human}{DRONE_VARIANTS.get(str(variant), f' ({variant})')}"
        frame = own.rename(columns={"person": "participant"}).assign(
            condition=own["robot"], setting="drone"
        )
        result = paper.drone(frame, first=k)
        base = {"csv": CSV["drone"], "population": population, "measure": claim.measure,
                "belief_entropy_drone": str(variant)}  # fmt: skip
        if claim.id == "drone-reverse":
            row = next(r for r in result["robots_by_interaction"]
                       if {r["a"], r["b"]} == {"stackelberg", variant})  # fmt: skip
            sign = 1.0 if row["a"] == "stackelberg" else -1.0
            means = {row["a"]: row["a_mean"], row["b"]: row["b_mean"]}
            s, b = means["stackelberg"], means[variant]
            statistic = row.get("statistic")
            ours = {
                "statistic": None if statistic is None else sign * statistic,
                "statistic_name": "t", "df": row.get("df"), "pvalue": row.get("pvalue"),
                "n": row["pairs"], "stackelberg_mean": s, "belief_entropy_mean": b,
                "direction": None if s is None else "higher:stackelberg" if s > b
                else "higher:belief-entropy" if b > s else "none",
                "note": row.get("note"),
                "inputs": base | {"pairing": "participant x interaction number",
                                  "x": "stackelberg", "y": str(variant)},
            }  # fmt: skip
        else:
            row = next(r for r in result["first_last"] if r["condition"] == "stackelberg")
            ours = {
                "statistic": row.get("statistic"), "statistic_name": "t", "df": row.get("df"),
                "pvalue": row.get("pvalue"), "n": row["pairs"], "k": k,
                "first_mean": row.get("first_mean"), "last_mean": row.get("last_mean"),
                "direction": _first_last_direction(row.get("first_mean"), row.get("last_mean")),
                "note": row.get("note"),
                "inputs": base | {"robot": "stackelberg", "k": k, "x": "first", "y": "last",
                                  "pairing": f"mean of the first vs last {k} per participant"},
            }  # fmt: skip
        ours = _agree(claim, _result(str(population), ours), claim.n)
        if claim.id == "drone-reverse":
            ours["n_note"] = (
                f"n = {ours['n']} here ({ours['n'] // max(1, crossings)} people x {crossings}); "
                f"the paper's t(327) has 328 pairs, more than its 11 x 25 = 275"
            )
            ours["n_matches"] = False
        out.append(ours)
    return out


def evaluate(
    frames: dict[str, pd.DataFrame], summary: dict[str, Any], crossings: int
) -> list[dict[str, Any]]:
    """Every claim with the paper's values and ours, per population."""
    out = []
    for claim in CLAIMS:
        if claim.experiment == "online":
            # The paper's pooled Z counts participant x setting pairs: -5.798 is exactly 49 of
            # its 135 pairs rising and 6 falling (analysis.calibration.PAPER).
            stacked = claim.setting == POOLED
            ours = _first_vs_last(claim, frames["online"], "wilcoxon", CSV["online"], stacked)
        elif claim.experiment == "inperson":
            stacked = claim.setting == POOLED
            ours = _first_vs_last(claim, frames["inperson"], "t", CSV["inperson"], stacked)
        elif claim.experiment == "grid":
            ours = _grid(claim, summary)
        else:
            ours = _drone(claim, frames["drone"], crossings)
        seen = power.at_paper(claim)
        out.append({**asdict(claim), "paper": _paper(claim), "power": seen, "ours": ours})
    return out


def _paper(claim: Claim) -> dict[str, Any]:
    return {
        "statistic": claim.statistic, "df": claim.df, "p": claim.p, "n": claim.n,
        "significant": claim.significant, "direction": claim.direction,
    }  # fmt: skip


# --- figures in the paper's layouts -------------------------------------------------


def figures(frames: dict[str, pd.DataFrame], summary: dict[str, Any]) -> dict[str, str]:
    """Standalone SVGs: Figure 2 (online pass %, in-person lane progress), 4 and 5, and the
    panels the claims' rows show (keyed by claim id)."""
    online = frames["online"].assign(condition=frames["online"]["population"])
    inperson = frames["inperson"].assign(condition=frames["inperson"]["population"])
    people = colors(sorted(online["population"].unique()))
    settings = ["highway", "intersection", "roundabout", POOLED]
    passed = records(pass_by_interaction(online, pooled=True))
    progress = records(by_interaction(inperson, "lane_progress_m", pooled=True))
    top = {
        s: line_panel([r for r in passed if r["setting"] == s], "pass_pct", "se_pct",
                      TITLES[s], "pass %", people, (0, 100), key=f"pass-{s}")
        for s in settings
    }  # fmt: skip
    bottom = {
        s: line_panel([r for r in progress if r["setting"] == s], "mean", "se", TITLES[s],
                      "lane progress (m)", people, key=f"progress-{s}")
        for s in settings
    }  # fmt: skip
    robots = colors(summary["robots"])
    bar_rows = [
        {"group": p["human"], "condition": p["robot"], "n": p["n"],
         "mean": p["lane_progress_m_mean"], "se": p["lane_progress_m_se"]}
        for p in summary["pairs"]
    ]  # fmt: skip
    marks = [{"group": c["human"], "a": c["a"], "b": c["b"], "pvalue_adj": c["p_adj"]}
             for c in summary["posthoc"]]  # fmt: skip
    fig4 = bars(bar_rows, marks, robots)
    drone = frames["drone"]
    if "variant" not in drone:
        drone = drone.assign(variant="belief-entropy")
    panel = drone["human"] + drone["variant"].map(lambda v: DRONE_VARIANTS.get(v, f" ({v})"))
    reverse = records(
        by_interaction(
            drone.rename(columns={"person": "participant"}).assign(
                setting=panel, condition=drone["robot"]
            ),
            "robot_reversed_s",
        )
    )
    two = colors(["stackelberg", *sorted(set(drone["robot"]) - {"stackelberg"})])
    fig5_panels = [
        line_panel([r for r in reverse if r["setting"] == h], "mean", "se", h,
                   "time reversed (s)", two, key=f"reverse-{h}")
        for h in sorted(panel.unique())
    ]  # fmt: skip
    fig5 = composed(fig5_panels, (), two, "Figure 5 layout: time the drone reversed (±1 SE)")
    out = {
        "figure2-online": composed(
            list(top.values()), (), people,
            "Figure 2 layout, top: online bots' pass % by interaction (±1 SE)",
        ),
        "figure2-inperson": composed(
            list(bottom.values()), (), people,
            "Figure 2 layout, bottom: simulated drivers' lane progress (±1 SE)",
        ),
        "figure4": composed([fig4], (), robots,
                            "Figure 4 layout: average lane progress (* Holm p < .05)"),
        "figure5": fig5,
    }  # fmt: skip
    for claim in CLAIMS:  # what a claim's row shows, with its colour key
        if claim.experiment == "online":
            out[claim.id] = legend(people) + top[claim.setting or POOLED]
        elif claim.experiment == "inperson":
            out[claim.id] = legend(people) + bottom[claim.setting or POOLED]
        elif claim.experiment == "grid":
            out[claim.id] = legend(robots) + fig4
        else:
            out[claim.id] = legend(two) + "".join(fig5_panels)
    return out


def _natural(svg: str) -> str:
    """An SVG at its own width (a page would stretch it to the column's)."""
    width, _ = _size(svg)
    return svg.replace("<svg ", f'<svg width="{width:.0f}" ', 1)


# --- the page -----------------------------------------------------------------------


def _num(v: Any, digits: int = 2) -> str:
    return "—" if v is None else f"{v:.{digits}f}"


def _p(p: float | None) -> str:
    if p is None:
        return "p undefined"
    return "p < .001" if p < 0.001 else f"p = {p:.3f}".replace("0.", ".", 1)


def paper_text(c: dict[str, Any]) -> str:
    p = c["paper"]
    name = {"wilcoxon": "Z", "paired_t": "t", "rm_anova": "F", "holm_t": "t"}[c["test"]]
    stat = (
        f"{name}({p['df']}) = {p['statistic']}" if p["df"] is not None and p["statistic"]
        else f"{name} = {p['statistic']}" if p["statistic"] is not None else "significant"
        if p["significant"] else "not significant"
    )  # fmt: skip
    return f"{stat}, p {p['p']}, n = {p['n']}"


def seen_text(c: dict[str, Any]) -> str:
    """The "would we have seen it?" cell: the power at the paper's n and what sized it."""
    seen = c.get("power") or {}
    if seen.get("rate") is None:
        return f"n/a: {seen.get('how', 'not computed')}"
    return f"power {seen['rate']:.2f} at n = {seen['n']} ({seen['method']}; {seen['how']})"


def ours_text(o: dict[str, Any]) -> str:
    if o.get("statistic") is None:
        return f"{o.get('note') or 'undefined'} (n = {o.get('n')})"
    name = o["statistic_name"]
    df = f"({o['df']}, {o['df2']})" if o.get("df2") is not None else (
        f"({o['df']})" if o.get("df") is not None else "")  # fmt: skip
    adj = " (Holm)" if "pvalue_unadjusted" in o else ""
    adj += " (exact)" if o.get("p_method") == "exact" else ""
    return f"{name}{df} = {o['statistic']:.2f}, {_p(o['pvalue'])}{adj}, n = {o['n']}"


def _mark(v: bool | None) -> str:
    if v is None:
        return "<span class='na'>n/a</span>"
    return "<span class='yes'>agrees</span>" if v else "<span class='no'>differs</span>"


def _means(o: dict[str, Any]) -> str:
    if "first_mean" in o and o["first_mean"] is not None:
        return f"first {_num(o['first_mean'])} → last {_num(o['last_mean'])}"
    if "belief_entropy_mean" in o and "stackelberg_mean" in o:
        return (f"Stackelberg {_num(o['stackelberg_mean'], 3)} vs Belief Entropy "
                f"{_num(o['belief_entropy_mean'], 3)} s")  # fmt: skip
    if "other_mean" in o:
        return f"{o['inputs']['x']} {_num(o['other_mean'])} vs Belief Entropy " + _num(
            o["belief_entropy_mean"]
        )
    return ""


def html(claims: list[dict[str, Any]], run: dict[str, Any], svgs: dict[str, str]) -> str:
    rows = []
    for c in claims:
        ours = "".join(
            f"<div class='pop'><b>{escape(o['population'])}</b>: {escape(ours_text(o))}"
            f"<br><span class='muted'>{escape(_means(o))}</span>"
            f"<br>direction {_mark(o['agree']['direction'])}, "
            f"significance {_mark(o['agree']['significance'])}"
            + (f"<br><span class='n'>{escape(o['n_note'])}</span>" if o.get("n_note") else "")
            + "</div>"
            for o in c["ours"]
        )
        rows.append(
            f"<tr data-claim='{escape(c['id'])}'><td class='sec'>§{escape(c['section'])}<br>"
            f"<code>{escape(c['id'])}</code></td><td>{escape(c['statement'])}"
            f"<div class='stat'>{escape(paper_text(c))}</div>"
            f"<div class='seen'>would we have seen it? {escape(seen_text(c))}</div></td>"
            f"<td>{ours}</td>"
            f"<td class='fig'>{svgs[c['id']]}</td></tr>"
        )
    sizes = run["sizes"]
    differs = [k for k, v in sizes.items() if v != run["paper_sizes"][k]]
    warn = (
        f"<p class='n'>This run's sizes differ from the paper's ({', '.join(differs)}): "
        "every row's n says so.</p>"
        if differs
        else ""
    )
    full = "".join(
        f"<figure>{_natural(svgs[k])}</figure>"
        for k in ("figure2-online", "figure2-inperson", "figure4", "figure5")
    )
    wall = ", ".join(f"{k.removesuffix('_s')} {v} s" for k, v in run["wall"].items())
    tally = _summary(claims)
    data = ", ".join(f"<a href='{escape(f)}'>{escape(f)}</a>" for f in CSV.values())
    return f"""<!doctype html><html lang="en"><head><meta charset="utf-8">
<title>The paper's claims, reproduced with simulated participants</title><style>{STYLE}
body {{ max-width: 1500px; }} td {{ vertical-align: top; }} td.sec {{ white-space: nowrap; }}
td.fig {{ width: 340px; }} td.fig svg {{ width: 100%; height: auto; }}
.stat {{ margin-top: .4rem; font-weight: 600; }} .pop {{ margin-bottom: .5rem; }}
.seen {{ margin-top: .3rem; color: #5a6472; }}
.yes {{ color: #1a7f37; font-weight: 600; }} .no {{ color: #b42318; font-weight: 600; }}
.na {{ color: #5a6472; }} .n {{ color: #9a6700; }}
figure {{ margin: 1rem 0; }} figure svg {{ max-width: 100%; height: auto; }}
td.fig .legend {{ font-size: .8rem; gap: .6rem; margin: 0 0 .2rem; }}
.summary td {{ padding: .2rem .6rem; }}
</style></head><body>
<h1>The paper's claims beside ours</h1>
<p>Seed {run["seed"]}{" (quick)" if run["quick"] else ""}; simulated participants only
(<code>influence reproduce</code>). Sizes: {escape(json.dumps(sizes))}. Wall time: {wall}.</p>
{warn}
<p>Where each experiment's participants came from: {PATHS}</p>
<p>The data every statistic is computed from: {data}.</p>
<table class="summary"><tr><th>results</th><th>direction agrees</th>
<th>significance agrees</th><th>both</th></tr>{tally}</table>
<table><thead><tr><th>claim</th><th>the paper</th><th>ours (same test)</th>
<th>our figure</th></tr></thead><tbody>{"".join(rows)}</tbody></table>
<h2>Our figures in the paper's layouts</h2>{full}
</body></html>
"""


PATHS = (
    "§4 online: bots of each adaptive type (memory, belief, and outcome learners drawn from "
    "the population) took a demo-configured study each over HTTP "
    "(<code>influence serve</code>, <code>influence bots</code>), read back through the long "
    "export; §4 in person: simulated drivers through the simulation runner's closed loop "
    "(<code>sim/episode.py</code>, the replanning robot of the live drives); §5: "
    "<code>influence simulate</code>'s grid of the 4 robots with the paper's 5 humans and 10 "
    "outcome learners; §6: each simulated person meets the Stackelberg drone and a Belief "
    "Entropy drone in a balanced order (<code>humans/within.py</code>), the text's (eq. M4) "
    "and, with the same people, the authors' (their random radius switch)."
)


def _summary(claims: list[dict[str, Any]]) -> str:
    """Per experiment: of our results, how many agree with the paper (n/a left out)."""
    rows = []
    for experiment in ("online", "inperson", "grid", "drone"):
        ours = [o for c in claims if c["experiment"] == experiment for o in c["ours"]]
        cells = []
        for key in ("direction", "significance"):
            known = [o["agree"][key] for o in ours if o["agree"][key] is not None]
            cells.append(f"{sum(known)} of {len(known)}")
        both = sum(bool(o["agree"]["direction"] is not False and o["agree"]["significance"])
                   for o in ours)  # fmt: skip
        rows.append(f"<tr><td>{experiment} ({len(ours)})</td><td>{cells[0]}</td>"
                    f"<td>{cells[1]}</td><td>{both} of {len(ours)}</td></tr>")  # fmt: skip
    return "".join(rows)


def markdown(claims: list[dict[str, Any]]) -> str:
    """The claims table as Markdown (README's "Reproducing the paper")."""

    def word(v: bool | None) -> str:
        return "n/a" if v is None else "yes" if v else "**no**"

    lines = [
        "| § | claim | the paper | would we have seen it? | ours | direction agrees "
        "| significance agrees |",
        "|---|---|---|---|---|---|---|",
    ]
    for c in claims:
        ours = "<br>".join(f"{o['population']}: {ours_text(o)}" for o in c["ours"])
        direction = "<br>".join(word(o["agree"]["direction"]) for o in c["ours"])
        significance = "<br>".join(word(o["agree"]["significance"]) for o in c["ours"])
        lines.append(
            f"| {c['section']} | `{c['id']}` | {paper_text(c)} | {seen_text(c)} | {ours} | "
            f"{direction} | {significance} |"
        )
    return "\n".join(lines) + "\n"


def write(
    out: Path,
    run: dict[str, Any],
    frames: dict[str, pd.DataFrame],
    summary: dict[str, Any],
    records_: list[Any],
) -> dict[str, Any]:
    """Write everything into ``out``; returns claims.json's content."""
    out.mkdir(parents=True, exist_ok=True)
    paths = {}
    for name, frame in frames.items():
        paths[name] = out / CSV[name]
        frame.to_csv(paths[name], index=False)
    if records_:  # simulate's own report, with example paths (a re-render has no states)
        simulation.write(json_ready(summary), records_, out / "grid")
    claims = json_ready(evaluate(frames, summary, run["sizes"]["crossings"]))
    svgs = figures(frames, summary)
    (out / "figures").mkdir(exist_ok=True)
    for name in ("figure2-online", "figure2-inperson", "figure4", "figure5"):
        (out / "figures" / f"{name}.svg").write_text(svgs[name], encoding="utf-8")
    result = {"run": run, "csv": CSV, "claims": claims}
    (out / "claims.json").write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
    (out / "claims.html").write_text(html(claims, run, svgs), encoding="utf-8")
    (out / "claims.md").write_text(markdown(claims), encoding="utf-8")
    return result


def render(out: Path) -> dict[str, Any]:
    """claims.json and claims.html again from an earlier run's CSVs in ``out`` (what the
    statistics are computed from), e.g. after a change to the page."""
    run = json.loads((out / "claims.json").read_text(encoding="utf-8"))["run"]
    frames = {name: pd.read_csv(out / path) for name, path in CSV.items()}
    grid = frames["grid"]
    robots = list(dict.fromkeys(grid["robot"]))
    # A population type's people (``<type>#<i>``) are one human type of the grid.
    humans = list(dict.fromkeys(grid["human"].str.partition("#")[0]))
    summary = simulation.summarize(grid, robots, humans, run["seed"], run["sizes"]["grid"], 0.0)
    return write(out, run, frames, summary, [])
