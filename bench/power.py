"""``influence bench power``: the positive and negative controls of issue 27 at large R.

Each check is a design and planted effect, its replicates and what it must show:

- null: the pooled first-vs-last Wilcoxon at n = 45 rejects at alpha (R >= 500);
- learning: slope .12 on the highway and intersection, .04 on the roundabout: pooled
  detection >= .9, the highway's about .8 (its exact power enumerated beside it);
- in person: the paired t at n = 10 with d = .76 detects at the noncentral t's .58;
- the two power curves (online pooled Wilcoxon, in-person pooled paired t), as SVG in
  ``out`` with the paper's n marked.

Speed: replicate studies per second of the fast path, measured in the same run.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from analysis import power as pw
from analysis.curves import POOLED
from analysis.figures import power_curve
from analysis.report import json_ready
from server.humans.planted import parse

OUT = Path("docs/power")


def _row(rows: list[dict[str, Any]], setting: str) -> dict[str, Any]:
    return next(r for r in rows if r["setting"] == setting)


def _check(
    name: str, kind: str, spec: str, n: int, replicates: int, seed: int,
    verdict: Callable[[list[dict[str, Any]]], dict[str, Any]],
) -> dict[str, Any]:  # fmt: skip
    design = pw.design_of(kind, None, n, parse(spec))
    t0 = time.perf_counter()
    rows = pw.rates(design, pw.run(design, replicates, seed))
    wall = time.perf_counter() - t0
    return {"check": name, "design": kind, "planted": spec, "n": n, "replicates": replicates,
            "seed": seed, "wall_s": round(wall, 1),
            "replicates_per_s": round(replicates / wall, 1), "tests": rows,
            **verdict(rows)}  # fmt: skip


def _null(rows: list[dict[str, Any]]) -> dict[str, Any]:
    pooled = _row(rows, "all")
    return {"shows": "pooled rejection rate's 95% interval contains .05",
            "holds": pooled["ci"][0] <= 0.05 <= pooled["ci"][1]}  # fmt: skip


def _learning(rows: list[dict[str, Any]]) -> dict[str, Any]:
    pooled, highway = _row(rows, "all"), _row(rows, "highway")
    return {"shows": "pooled >= .9; highway about .8 (interval holds its exact power)",
            "holds": pooled["rate"] >= 0.9
            and highway["ci"][0] <= highway["analytic"] <= highway["ci"][1]}  # fmt: skip


def _inperson(rows: list[dict[str, Any]]) -> dict[str, Any]:
    hw = _row(rows, "highway")
    return {"shows": "highway's interval contains the analytic power (.58)",
            "holds": hw["ci"][0] <= hw["analytic"] <= hw["ci"][1]}  # fmt: skip


def run(replicates: int = 1000, seed: int = 0, out: Path = OUT) -> dict[str, Any]:
    checks = [
        _check("null", "online", "null", 45, replicates, seed, _null),
        _check("learning", "online", "learning", 45, replicates, seed, _learning),
        _check("slow learning", "online", "a=-1.4,b=0.04", 45, replicates, seed,
               lambda rows: {"shows": "slope .04 everywhere: low power", "holds": None}),
        _check("in person", "inperson", "d=0.76", 10, 2 * replicates, seed, _inperson),
    ]  # fmt: skip
    curves = {}
    out.mkdir(parents=True, exist_ok=True)
    for name, kind, spec, ns, setting in (
        ("online-pooled", "online", "learning", (10, 20, 30, 45, 60, 90), POOLED),
        ("online-highway", "online", "learning", (10, 20, 30, 45, 60, 90), "highway"),
        ("inperson-highway", "inperson", "d=0.76", (4, 6, 8, 10, 15, 20, 30), "highway"),
        ("inperson-pooled", "inperson", "d=0.76", (4, 6, 8, 10, 15, 20, 30), POOLED),
    ):
        design = pw.design_of(kind, None, pw.PAPER_N[kind], parse(spec))
        result = pw.power(design, replicates, seed, ns)
        test = "wilcoxon" if kind == "online" else "paired_t"
        points = [r for r in result["curve"] if (r["test"], r["setting"]) == (test, setting)]
        label = "Wilcoxon" if test == "wilcoxon" else "paired t"
        where = "pooled" if setting == POOLED else setting
        title = f"{label} first vs last, {where} ({'online' if kind == 'online' else 'in person'})"
        (out / f"{name}.svg").write_text(power_curve(points, title, pw.PAPER_N[kind]) + "\n")
        curves[name] = {"planted": spec, "points": points}
    result = {
        "replicates": replicates,
        "seed": seed,
        "checks": checks,
        "curves": curves,
        "command": f"influence bench power --replicates {replicates} --seed {seed}",
    }
    (out / "power.json").write_text(json.dumps(json_ready(result), indent=2) + "\n")
    return {"checks": [{k: c[k] for k in ("check", "shows", "holds", "replicates_per_s")}
                       for c in checks], "wrote": str(out)}  # fmt: skip
