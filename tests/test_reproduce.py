"""`influence reproduce --quick`: every claim reported, each statistic as scipy gives it
from the experiment's CSV. The outcome (whether a claim holds) is not checked."""

from __future__ import annotations

import itertools
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from analysis.paper_claims import CLAIMS

SETTINGS = ("highway", "intersection", "roundabout")
ADAPTIVE = ["belief", "memory", "outcome-learner"]
WALKING = [*ADAPTIVE, "threshold-learner"]
DRONES = {"belief-entropy": "", "belief-entropy-authors": " (authors' drone)"}
HUMANS = ["bc-first4", "bc-last4", "stackelberg", "memory", "belief", "outcome-learner"]
ROBOTS = ["stackelberg", "noise", "state-entropy", "belief-entropy"]

# One worker runs this module under pytest-xdist (`make test`, --dist loadgroup), so the
# module's reproduce run (`run`, a minute of work) is made once, not once per worker.
pytestmark = pytest.mark.xdist_group("reproduce")


@pytest.fixture(scope="module")
def run(tmp_path_factory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("reproduce")
    done = subprocess.run(
        [sys.executable, "-m", "server.cli", "reproduce", "--quick", "--seed", "3",
         "--out", str(out)],
        capture_output=True, text=True,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    assert "reproducing" in done.stderr  # the progress bar, on stderr
    return out, json.loads((out / "claims.json").read_text())


def _first_last(rows: pd.DataFrame, measure: str) -> pd.DataFrame:
    """Each participant's measure at the setting's first and last interaction."""
    lo, hi = rows["interaction"].min(), rows["interaction"].max()
    wide = rows.pivot_table(index="participant", columns="interaction", values=measure)
    return wide[[lo, hi]].dropna().set_axis(["first", "last"], axis=1)


def _pairs(data: pd.DataFrame, claim: dict, ours: dict) -> pd.DataFrame:
    own = data[data["population"] == ours["population"]]
    setting, measure = claim["setting"], claim["measure"]
    if setting != "all":
        return _first_last(own[own["setting"] == setting], measure)
    per = [_first_last(own[own["setting"] == s], measure) for s in SETTINGS]
    # The paper pools participant x setting pairs: its t(29) in person, its Z online.
    return pd.concat(per, ignore_index=True)


def _holm(p: list[float]) -> np.ndarray:
    order = np.argsort(p, kind="stable")
    stepped = np.maximum.accumulate((len(p) - np.arange(len(p))) * np.asarray(p)[order])
    out = np.empty(len(p))
    out[order] = np.minimum(1.0, stepped)
    return out


def _expected(out: Path, claim: dict, ours: dict) -> dict:
    """The statistic, p, df and n recomputed from the CSV with scipy (None: undefined)."""
    data = pd.read_csv(out / ours["inputs"]["csv"])
    if claim["experiment"] in ("online", "inperson"):
        pairs = _pairs(data, claim, ours)
        d = pairs["first"] - pairs["last"]
        base = {"n": len(pairs)}
        if claim["test"] == "wilcoxon":
            if (d == 0).all():
                return base | {"statistic": None}
            r = stats.wilcoxon(pairs["first"], pairs["last"], zero_method="wilcox",
                               correction=False, method="approx")  # fmt: skip
            # The p is exact up to 50 non-zero pairs. Every change of a 0/1 choice is +-1,
            # so the exact signed-rank test (given its tied ranks) is the sign test.
            changed = d[d != 0]
            assert set(changed.abs()) == {1}
            exact = stats.binomtest(int((changed > 0).sum()), len(changed), 0.5).pvalue
            return base | {"statistic": -abs(r.zstatistic), "rank_sum": r.statistic,
                           "pvalue": exact if len(changed) <= 50 else r.pvalue,
                           "pvalue_asymptotic": r.pvalue}  # fmt: skip
        if d.std(ddof=1) == 0:
            return base | {"statistic": None}
        r = stats.ttest_rel(pairs["first"], pairs["last"])
        return base | {"statistic": r.statistic, "pvalue": r.pvalue, "df": r.df}
    if claim["experiment"] == "grid":
        # A population type's people (``<type>#<i>``) are averaged per interaction.
        own = data[data["human"].str.partition("#")[0] == ours["population"]]
        wide = own.pivot_table(index="interaction", columns="robot", values="lane_progress_m")
        n, k = wide.shape
        if claim["test"] == "rm_anova":
            y = wide.to_numpy()
            grand = y.mean()
            ss_cond = n * ((y.mean(axis=0) - grand) ** 2).sum()
            ss_subj = k * ((y.mean(axis=1) - grand) ** 2).sum()
            ss_err = ((y - grand) ** 2).sum() - ss_cond - ss_subj
            df1, df2 = k - 1, (k - 1) * (n - 1)
            f = (ss_cond / df1) / (ss_err / df2)
            return {"statistic": f, "pvalue": stats.f.sf(f, df1, df2), "df": df1, "df2": df2,
                    "n": n}  # fmt: skip
        names = sorted(wide.columns)
        tests = {(a, b): stats.ttest_rel(wide[a], wide[b])
                 for a, b in itertools.combinations(names, 2)}  # fmt: skip
        adjusted = dict(zip(tests, _holm([t.pvalue for t in tests.values()]), strict=True))
        x, y = ours["inputs"]["x"], ours["inputs"]["y"]
        key, sign = ((x, y), 1.0) if (x, y) in tests else ((y, x), -1.0)
        return {"statistic": sign * tests[key].statistic, "pvalue": adjusted[key],
                "df": n - 1, "n": n}  # fmt: skip
    drone = ours["inputs"]["belief_entropy_drone"]
    human = ours["population"].removesuffix(DRONES[drone])
    own = data[(data["human"] == human) & (data["variant"] == drone)]
    if claim["id"] == "drone-reverse":
        wide = own.pivot_table(index=["person", "interaction"], columns="robot",
                               values="robot_reversed_s")  # fmt: skip
        first, last = wide["stackelberg"], wide[drone]
    else:
        k = ours["inputs"]["k"]
        s = own[own["robot"] == "stackelberg"]
        top = s["interaction"].max()
        first = s[s["interaction"] <= k].groupby("person")["robot_reversed_s"].mean()
        last = s[s["interaction"] > top - k].groupby("person")["robot_reversed_s"].mean()
    if (first - last).std(ddof=1) == 0 or len(first) < 2:
        return {"statistic": None, "n": len(first)}
    r = stats.ttest_rel(first, last)
    return {"statistic": r.statistic, "pvalue": r.pvalue, "df": r.df, "n": len(first)}


def test_every_paper_claim_is_reported_with_the_paper_values_and_each_population(run):
    _, result = run
    got = {c["id"]: c for c in result["claims"]}
    assert list(got) == [c.id for c in CLAIMS]
    for claim in CLAIMS:
        row = got[claim.id]
        assert row["statement"] == claim.statement and row["section"] == claim.section
        assert row["paper"]["statistic"] == claim.statistic and row["paper"]["n"] == claim.n
        populations = sorted(o["population"] for o in row["ours"])
        if claim.experiment == "grid":
            expected = HUMANS
        elif claim.experiment == "drone":
            expected = [f"{h}{label}" for h in WALKING for label in DRONES.values()]
        else:
            expected = ADAPTIVE
        assert populations == sorted(expected)
        for ours in row["ours"]:
            assert set(ours["agree"]) == {"direction", "significance"}
            # A quick run's n is never the paper's, and every row says so.
            assert ours["n_matches"] is False and ours["n_note"].startswith("n = ")


def test_each_reported_statistic_equals_scipys_from_the_experiments_csv(run):
    out, result = run
    assert set(result["csv"].values()) == {p.name for p in out.glob("*.csv")}
    checked = 0
    for claim in result["claims"]:
        for ours in claim["ours"]:
            want = _expected(out, claim, ours)
            where = f"{claim['id']} / {ours['population']}"
            assert ours["n"] == want["n"], where
            if want["statistic"] is None:
                assert ours["statistic"] is None and ours["note"], where
                continue
            checked += 1
            for key in ("statistic", "pvalue", "pvalue_asymptotic", "df", "df2", "rank_sum"):
                if key in want:
                    assert ours[key] == pytest.approx(want[key], rel=1e-9, abs=1e-12), (where, key)
            assert ours["significant"] == (ours["pvalue"] < 0.05), where
    assert checked >= 10  # most of the quick run's tests are defined


def test_the_page_has_one_row_per_claim_with_our_figure(run):
    out, _ = run
    page = (out / "claims.html").read_text()
    for claim in CLAIMS:
        assert page.count(f"data-claim='{claim.id}'") == 1
    assert page.count("<svg") >= len(CLAIMS) + 4  # a figure per row, and the four layouts
    for name in ("figure2-online", "figure2-inperson", "figure4", "figure5"):
        assert (out / "figures" / f"{name}.svg").read_text().startswith("<svg")
