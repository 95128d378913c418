"""`influence analyze`: the paper's analyses against oracles; the report of a bot-run study."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
import scipy.stats as sps
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from playwright.sync_api import expect
from statsmodels.stats.anova import AnovaRM

from analysis import paper
from analysis.curves import pass_by_interaction
from server.bots import run_bots
from server.store.auth import create_experimenter
from server.store.db import make_engine, session_factory, transaction
from server.study.config import ConditionConfig, StudyConfig
from tests.studies import create_open_study


def synthetic(seed: int, people: int = 12, interactions: int = 6) -> pd.DataFrame:
    """A long frame: every participant meets two robots in two settings; one is excluded."""
    rng = np.random.default_rng(seed)
    rows = []
    for p in range(1, people + 1):
        for c, effect in (("stackelberg", 0.0), ("noise", -3.0)):
            for s in ("highway", "intersection"):
                for i in range(1, interactions + 1):
                    rows.append({
                        "participant": p, "condition": c, "setting": s, "interaction": i,
                        "trial": len(rows), "excluded": int(p == people),
                        "passed": int(rng.random() < 0.3 + 0.05 * i),
                        "lane_progress_m": 40 + effect + 0.5 * i + rng.normal(0, 4),
                        "choice": "pass",
                    })  # fmt: skip
    return pd.DataFrame(rows)


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "server.cli", *args], capture_output=True,
                          text=True, timeout=300)  # fmt: skip


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 2**31))
def test_the_paper_analyses_match_scipy_and_statsmodels(seed):
    data = synthetic(seed)
    results = paper.analyze(data)
    kept = data[data["excluded"] == 0]
    assert results["summary"]["participants"] == 11
    assert results["summary"]["excluded_participants"] == 1
    assert results["summary"]["design"] == "within"

    def firstlast(rows, value):
        w = rows.pivot_table(index="participant", columns="interaction", values=value)
        return w[1].to_numpy(), w[6].to_numpy()

    for row in results["paired_t_first_last"]:
        if row["setting"] == "all":
            continue
        own = kept[(kept["condition"] == row["condition"]) & (kept["setting"] == row["setting"])]
        x, y = firstlast(own, "lane_progress_m")
        oracle = sps.ttest_rel(x, y)
        assert row["statistic"] == pytest.approx(oracle.statistic)
        assert row["pvalue"] == pytest.approx(oracle.pvalue)
    for row in results["wilcoxon_first_last"]:
        if row["setting"] == "all" or row["note"]:
            continue
        own = kept[(kept["condition"] == row["condition"]) & (kept["setting"] == row["setting"])]
        x, y = firstlast(own, "passed")
        oracle = sps.wilcoxon(x, y, zero_method="wilcox", correction=False, method="approx")
        assert row["pvalue_asymptotic"] == pytest.approx(oracle.pvalue)
        # The p the analysis stands by is exact at 11 pairs: every change is +-1, so the
        # signed-rank test given its tied ranks is the two-sided sign test.
        d = x - y
        sign = sps.binomtest(int((d > 0).sum()), int((d != 0).sum()), 0.5)
        assert row["method"] == "exact" and row["pvalue"] == pytest.approx(sign.pvalue)
    # The ANOVA across the robots, per setting: statsmodels on each participant's mean.
    for row in results["anova"]:
        own = kept if row["group"] == "all" else kept[kept["setting"] == row["group"]]
        cell = own.groupby(["participant", "condition"])["lane_progress_m"].mean().reset_index()
        fit = AnovaRM(cell, "lane_progress_m", "participant", within=["condition"]).fit()
        table = fit.anova_table.iloc[0]
        assert row["statistic"] == pytest.approx(table["F Value"])
        assert row["pvalue"] == pytest.approx(table["Pr > F"])
    # The pooled pass curve counts participants, each averaged over the settings.
    pooled = [r for r in results["pass_by_interaction"] if r["setting"] == "all"]
    assert all(r["n"] == 11 for r in pooled)
    one = kept[(kept["condition"] == "noise") & (kept["interaction"] == 1)]
    per_person = one.groupby("participant")["passed"].mean() * 100
    r = next(r for r in pooled if r["condition"] == "noise" and r["interaction"] == 1)
    assert r["pass_pct"] == pytest.approx(per_person.mean(), abs=1e-3)
    assert r["se_pct"] == pytest.approx(sps.sem(per_person), abs=1e-3)


def test_curves_of_a_setting_are_the_share_who_passed():
    data = synthetic(1)
    curves = pass_by_interaction(data)
    row = curves[(curves.setting == "highway") & (curves.condition == "stackelberg")
                 & (curves.interaction == 3)].iloc[0]  # fmt: skip
    own = data[
        (data.setting == "highway") & (data.condition == "stackelberg") & (data.interaction == 3)
    ]
    assert row["n"] == len(own)
    assert row["pass_pct"] == pytest.approx(100 * own["passed"].mean())
    assert row["se_pct"] == pytest.approx(100 * sps.sem(own["passed"]))


def test_untestable_comparisons_are_reported_with_their_reason():
    data = synthetic(2)
    data["passed"] = 1  # nobody changes: every difference is zero
    data["lane_progress_m"] = 40.0
    results = paper.analyze(data)
    assert all(r["note"] for r in results["wilcoxon_first_last"])
    assert all(r["note"] for r in results["paired_t_first_last"])


@pytest.fixture
def bot_study(site):
    """A within-subject study on a live server, taken by bots: two robots, two settings."""
    engine = make_engine(site.db_url)
    with transaction(session_factory(engine)) as s:
        create_experimenter(s, "ada", "correct horse battery", admin=True)
        create_open_study(s, StudyConfig(
            name="analysed", settings=["highway", "intersection"], trials_per_setting=3,
            conditions=[ConditionConfig(name="stackelberg"),
                        ConditionConfig(name="noise", planner="noise")],
            within=["stackelberg", "noise"],
        ))  # fmt: skip
    engine.dispose()
    tally = run_bots(site.url, "analysed", 6, 3, "random", seed=4)
    assert tally["completed"] == 6 and tally["errors"] == 0
    return site


def test_analyze_writes_the_report_from_a_bot_run_study(bot_study, tmp_path, new_page, shots):
    db = bot_study.db_url
    csv = tmp_path / "long.csv"
    assert _cli("export", "--db", db, "--study", "analysed", "--out", str(csv)).returncode == 0
    from_csv = _cli("analyze", "--trials", str(csv), "--out", str(tmp_path / "a"), "--json")
    assert from_csv.returncode == 0, from_csv.stderr
    from_db = _cli("analyze", "--db", db, "--study", "analysed", "--out", str(shots), "--json")
    assert from_db.returncode == 0, from_db.stderr
    results = json.loads(from_db.stdout)
    assert json.loads(from_csv.stdout) == results  # the database and its export agree
    assert results["summary"] == {
        "trials": 6 * 12, "participants": 6, "excluded_participants": 0, "incomplete_trials": 0,
        "conditions": ["noise", "stackelberg"], "settings": ["highway", "intersection"],
        "design": "within", "group": None,
    }  # fmt: skip
    assert [r["group"] for r in results["anova"]] == ["highway", "intersection", "all"]
    assert all(r["df1"] == 1 and r["df2"] == 5 for r in results["anova"])
    for name in ("results.json", "report.html", "wilcoxon_first_last.csv", "anova.csv"):
        assert (shots / name).stat().st_size > 0
    table = pd.read_csv(shots / "paired_t_first_last.csv")
    assert len(table) == 2 * 3  # two robots x (two settings + pooled)

    page = new_page(width=1280, height=1000)
    page.goto((shots / "report.html").as_uri())
    expect(page.locator("h1")).to_have_text("Analysis of study analysed")
    for s in ("highway", "intersection", "all"):
        expect(page.locator(f'svg[data-panel="pass-{s}"] polyline.curve')).to_have_count(2)
        expect(page.locator(f'svg[data-panel="progress-{s}"] polyline.curve')).to_have_count(2)
    expect(page.locator("svg.bars rect.bar")).to_have_count(2 * 3)
    expect(page.locator("svg.trajectory")).to_have_count(4)  # first and last, per robot
    page.screenshot(path=str(shots / "report.png"), full_page=True)


def test_analyze_refuses_bad_input_with_a_clear_message(tmp_path):
    r = _cli("analyze", "--out", str(tmp_path))
    assert r.returncode == 2 and "either --db URL --study NAME or --trials" in r.stderr
    bad = tmp_path / "bad.csv"
    bad.write_text("a,b\n1,2\n")
    r = _cli("analyze", "--trials", str(bad), "--out", str(tmp_path / "o"))
    assert r.returncode == 2 and "is not a long export" in r.stderr
    db = f"sqlite:///{tmp_path / 'empty.db'}"
    assert _cli("migrate", "--db", db).returncode == 0
    r = _cli("analyze", "--db", db, "--study", "nope", "--out", str(tmp_path / "o"))
    assert r.returncode == 2 and "nope" in r.stderr
    assert not (tmp_path / "o").exists()


def test_the_drone_analyses_match_scipy():
    rng = np.random.default_rng(7)
    rows = []
    for p in range(1, 9):
        for c, base in (("stackelberg", 2.0), ("belief-entropy", 1.2)):
            for i in range(1, 26):
                rows.append(
                    {
                        "participant": p,
                        "condition": c,
                        "setting": "drone",
                        "interaction": i,
                        "trial": len(rows),
                        "excluded": 0,
                        "complete": 1,
                        "passed": 0,
                        "choice": "yield",
                        "lane_progress_m": 5.0,
                        "robot_reversed_s": max(0.0, base - 0.03 * i + rng.normal(0, 0.4)),
                    }
                )
    data = pd.DataFrame(rows)
    results = paper.analyze(data)["drone"]
    means = data.pivot_table(index="participant", columns="condition", values="robot_reversed_s")
    (robots,) = results["robots"]
    oracle = sps.ttest_rel(means["belief-entropy"], means["stackelberg"])
    assert (robots["a"], robots["b"]) == ("belief-entropy", "stackelberg")
    assert robots["statistic"] == pytest.approx(oracle.statistic) and robots["df"] == 7
    (pooled,) = results["robots_by_interaction"]
    wide = data.pivot_table(
        index=["participant", "interaction"], columns="condition", values="robot_reversed_s"
    )
    assert pooled["df"] == 8 * 25 - 1
    assert pooled["statistic"] == pytest.approx(
        sps.ttest_rel(wide["belief-entropy"], wide["stackelberg"]).statistic
    )
    halves = {r["condition"]: r for r in results["first_last"]}
    own = data[data.condition == "stackelberg"]
    first = own[own.interaction <= 8].groupby("participant").robot_reversed_s.mean()
    last = own[own.interaction > 17].groupby("participant").robot_reversed_s.mean()
    assert halves["stackelberg"]["statistic"] == pytest.approx(sps.ttest_rel(first, last).statistic)
    # An incomplete drive is left out of everything.
    cut = data.copy()
    cut.loc[0, "complete"] = 0
    cut.loc[0, "robot_reversed_s"] = 1e6
    assert paper.analyze(cut)["summary"]["incomplete_trials"] == 1
    assert paper.analyze(cut)["drone"]["robots"][0]["b_mean"] < 10
