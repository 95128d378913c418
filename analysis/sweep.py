"""Where the paper's simulation claims hold: the experiments over a grid of model parameters.

Each cell of the grid (one value per swept ``PlannerConfig`` parameter, for
the robots and the simulated humans alike) runs the highway experiment
(section 5) and the drone crossing (section 6) and judges three claims:

decay
    against the Stackelberg robot, an adaptive human (memory, belief) makes
    significantly more lane progress over its last interactions than its
    first (paired t, p < .05): influence wears off as it learns;
belief_entropy
    the Belief Entropy robot leaves a human type significantly less lane
    progress than both the Stackelberg and the Noise robot (Holm p < .05);
reverse_time
    in the drone crossing the Stackelberg drone reverses significantly longer
    than the Belief Entropy drone (paired by interaction, p < .05).

A cell's value for a claim is the share of human types for which it holds.
Every cell's pairs are submitted at once, so local processes or a Dask
cluster work through the whole grid together.
"""

from __future__ import annotations

import csv
import itertools
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from analysis import simulation
from analysis.figures import heatmap
from server.humans.experiment import (
    by_pair,
    check,
    default_participants,
    groups,
    run_jobs,
)
from server.planners.config import PlannerConfig

CLAIMS = ("decay", "belief_entropy", "reverse_time")
DRONE_INTERACTIONS = 25  # the paper's drone study: 25 interactions with each robot


def parse(specs: Sequence[str]) -> dict[str, list[Any]]:
    """``["belief_lambda=0,10", "human_beta=1,inf"]`` -> the grid's axes (values checked)."""
    axes: dict[str, list[Any]] = {}
    for spec in specs:
        key, sep, values = spec.partition("=")
        key = key.strip()
        if not sep or not key or not values.strip():
            raise ValueError(f"--sweep takes NAME=V1,V2,...; got {spec!r}")
        if key in axes:
            raise ValueError(f"--sweep names {key!r} twice")
        parsed = [_value(v.strip()) for v in values.split(",") if v.strip()]
        for v in parsed:
            PlannerConfig.from_dict({key: v})  # unknown names and bad values are refused here
        axes[key] = parsed
    return axes


def _value(text: str) -> Any:
    if text.lower() in ("inf", "infinity"):
        return math.inf
    try:
        return int(text) if text.lstrip("-").isdigit() else float(text)
    except ValueError:
        return text


def cells(axes: dict[str, list[Any]]) -> list[dict[str, Any]]:
    keys = list(axes)
    return [dict(zip(keys, combo, strict=True)) for combo in itertools.product(*axes.values())]


def verdicts(highway: dict[str, Any] | None, drone: dict[str, Any] | None) -> dict[str, Any]:
    """Each claim's share of human types for which it holds, and who they are."""
    out: dict[str, Any] = {}
    if highway is not None:
        decay = [
            row for row in highway["long_term"]
            if row["robot"] == "stackelberg" and row["human"] in simulation.ADAPTIVE
        ]  # fmt: skip
        holds = [r["human"] for r in decay if r.get("p") is not None and r["p"] < 0.05
                 and r["last_mean"] > r["first_mean"]]  # fmt: skip
        out["decay"] = _share(holds, [r["human"] for r in decay])
        by_human: dict[str, list[bool]] = {}
        for v in highway["belief_entropy"]:
            by_human.setdefault(v["human"], []).append(v["significantly_lower"])
        lower = [h for h, flags in by_human.items() if len(flags) == 2 and all(flags)]
        out["belief_entropy"] = _share(lower, list(by_human))
    if drone is not None:
        rows = drone["reverse_time"]
        longer = [r["human"] for r in rows if r.get("p") is not None and r["p"] < 0.05
                  and r["stackelberg_mean"] > r["belief_entropy_mean"]]  # fmt: skip
        out["reverse_time"] = _share(longer, [r["human"] for r in rows])
    return out


def _share(holds: list[str], of: list[str]) -> dict[str, Any]:
    return {"share": len(holds) / len(of) if of else None, "holds_for": holds, "of": of}


def run(
    axes: dict[str, list[Any]],
    interactions: int,
    seed: int,
    processes: int | None = None,
    progress: Callable[[int], None] | None = None,
    scheduler: str | None = None,
    drone_interactions: int = DRONE_INTERACTIONS,
) -> list[dict[str, Any]]:
    """Every cell's verdicts (and its parameter values)."""
    grid = cells(axes)
    runs = {
        "highway": (*default_participants("highway"), interactions),
        "drone": (*default_participants("drone"), drone_interactions),
    }
    jobs, where = [], []
    for c, params in enumerate(grid):
        frozen = tuple(sorted(params.items()))
        for setting, (robots, people, n) in runs.items():
            check(robots, people, n, setting)
            for job in groups(robots, people, n, seed, setting, frozen):
                jobs.append(job)
                where.append((c, setting))
    results = run_jobs(jobs, processes, progress, scheduler)
    out = []
    for c, params in enumerate(grid):
        summaries = {}
        for setting, (robots, people, n) in runs.items():
            mine = [
                (j, r) for j, r, w in zip(jobs, results, where, strict=True) if w == (c, setting)
            ]
            pairs = by_pair([j for j, _ in mine], [r for _, r in mine])
            records = [x for h in people for r in robots for x in pairs[(r, h)]]
            data = simulation.frame(records)
            summaries[setting] = simulation.summarize(
                data, list(robots), list(people), seed, n, 0.0, setting
            )
        out.append({**params, **verdicts(summaries["highway"], summaries["drone"])})
    return out


def write(sweep: list[dict[str, Any]], axes: dict[str, list[Any]], out: Path) -> dict[str, Path]:
    """For each claim, a heat map (SVG) and a table (CSV) of where it holds."""
    out.mkdir(parents=True, exist_ok=True)
    keys = list(axes)
    x_key, y_key = keys[0], keys[1] if len(keys) > 1 else None
    paths = {}
    for claim in CLAIMS:
        rows = [
            {**{k: _label(c[k]) for k in keys}, "share": c[claim]["share"],
             "holds_for": " ".join(c[claim]["holds_for"]), "of": " ".join(c[claim]["of"])}
            for c in sweep if claim in c
        ]  # fmt: skip
        if not rows:
            continue
        csv_path = out / f"sweep-{claim}.csv"
        with open(csv_path, "w", newline="", encoding="utf-8") as f:
            writer = csv.DictWriter(f, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)
        svg_path = out / f"sweep-{claim}.svg"
        title = f"{claim.replace('_', ' ')}: share of human types for which it holds"
        svg_path.write_text(heatmap(rows, x_key, y_key, "share", title), encoding="utf-8")
        paths[f"sweep_{claim}"], paths[f"sweep_{claim}_svg"] = csv_path, svg_path
    return paths


def _label(v: Any) -> Any:
    return "inf" if isinstance(v, float) and math.isinf(v) else v
