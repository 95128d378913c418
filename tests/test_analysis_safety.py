"""Issue 28, finding 2: `influence analyze` is safe at face value.

Completers only by default (and the report says who was left out and why), a robot
comparison for a between-subject design, the exact Wilcoxon where n is small with SPSS's Z
still given, and a warning on every test too small to read.
"""

from __future__ import annotations

import json
import subprocess
import sys

import httpx
import numpy as np
import pandas as pd
import pingouin as pg
import pytest
import scipy.stats as sps
from playwright.sync_api import expect

from analysis import load, paper
from server.bots import run_bots
from server.clock import ManualClock
from server.store.auth import create_experimenter
from server.store.db import make_engine, session_factory, transaction
from server.study.config import ConditionConfig, StudyConfig
from tests.conftest import ADMIN_PASSWORD, LiveServer
from tests.participant_client import Walker
from tests.studies import create_open_study

# Cheap planning: these tests are about the analyses of what was stored, not the robots.
CHEAP = {"horizon": 2, "ce_iterations": 0}
TWO_ROBOTS = [
    ConditionConfig(name="stackelberg", params=CHEAP),
    ConditionConfig(name="noise", planner="noise", params=CHEAP),
]


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "server.cli", *args], capture_output=True,
                          text=True, timeout=300)  # fmt: skip


def _make(db_url: str, config: StudyConfig) -> None:
    engine = make_engine(db_url)
    with transaction(session_factory(engine)) as s:
        create_open_study(s, config)
        create_experimenter(s, "ada", ADMIN_PASSWORD, admin=True)
    engine.dispose()


def test_analyze_keeps_only_completers_by_default_and_says_who_was_left_out_and_why(
    db_url, tmp_path
):
    """Four completers, one who quit at trial 6 (timed out) and one still in progress: the
    analysis and the monitor's curves count the four at every interaction, and say so."""
    clock = ManualClock()
    with LiveServer(db_url, clock=clock) as live, httpx.Client(base_url=live.url,
                                                              timeout=60) as http:  # fmt: skip
        _make(db_url, StudyConfig(name="quit", settings=["highway", "intersection"],
                                  trials_per_setting=4, conditions=TWO_ROBOTS,
                                  timeout_minutes=30))  # fmt: skip
        for i in range(4):
            w = Walker(http, "quit", PROLIFIC_PID=f"done{i}")
            w.qualify()
            w.finish("pass" if i % 2 else "yield")
            assert w.state["status"] == "completed"
        quitter = Walker(http, "quit", PROLIFIC_PID="quitter")
        quitter.qualify()
        for _ in range(6):
            quitter.trial("pass")
        clock.advance(31 * 60)  # the quitter closed the tab after trial 6
        busy = Walker(http, "quit", PROLIFIC_PID="busy")  # this arrival times the quitter out
        busy.qualify()
        busy.trial("pass")
        token = http.post("/api/admin/token", json={"username": "ada", "password": ADMIN_PASSWORD})
        http.headers["authorization"] = f"Bearer {token.json()['token']}"
        monitor = http.get("/api/admin/studies/quit/monitor").json()
        everyone = http.get("/api/admin/studies/quit/monitor?include_incomplete=true").json()

    trials = load.trials(db_url, "quit")
    assert set(trials["status"]) == {"completed", "timed-out", "in-progress"}
    results = paper.analyze(trials)
    assert results["summary"]["participants"] == 4
    assert results["sample"] == {
        "completers_only": True, "participants": 4, "left_out": 2,
        "left_out_by_reason": {"timed-out": 1, "in-progress": 1}, "incomplete_included": {},
    }  # fmt: skip
    curves = [r for r in results["pass_by_interaction"] if r["setting"] != "all"]
    assert {r["n"] for r in curves} == {2}  # two completers per robot at every interaction
    for r in results["paired_t_first_last"]:
        assert r["pairs"] == 2
    assert monitor["curves_sample"]["left_out_by_reason"] == {"timed-out": 1, "in-progress": 1}
    assert {r["n"] for r in monitor["curves"]} == {2}
    assert len({r["n"] for r in everyone["curves"]}) > 1  # the quitter and the busy one
    assert everyone["curves_sample"]["completers_only"] is False

    out = _cli("analyze", "--db", db_url, "--study", "quit", "--out", str(tmp_path / "a"))
    assert out.returncode == 0, out.stderr
    assert "4 participants, 32 trials analysed; completers only; left out 2: 1 timed-out, " \
        "1 in-progress" in out.stdout  # fmt: skip
    kept = _cli("analyze", "--db", db_url, "--study", "quit", "--out", str(tmp_path / "b"),
                "--include-incomplete", "--json")  # fmt: skip
    assert kept.returncode == 0, kept.stderr
    sample = json.loads(kept.stdout)["sample"]
    assert sample["participants"] == 6 and sample["left_out"] == 0
    assert sample["incomplete_included"] == {"in-progress": 1, "timed-out": 1}
    report = (tmp_path / "a" / "report.html").read_text()
    assert "completers only; left out 2: 1 timed-out, 1 in-progress" in report


def test_an_export_without_the_status_column_is_refused_unless_incomplete_ones_are_wanted(
    tmp_path,
):
    frame = pd.DataFrame({
        "participant": [1, 1], "condition": ["a", "a"], "setting": ["highway"] * 2,
        "interaction": [1, 2], "trial": [0, 1], "excluded": [0, 0], "passed": [0, 1],
        "lane_progress_m": [40.0, 41.0], "kind": ["online"] * 2, "attention": [0, 0],
        "complete": [1, 1],
    })  # fmt: skip
    from server.store.exports import LONG

    for column, _, _ in LONG:
        if column not in frame and column != "status":
            frame[column] = pd.NA
    old = tmp_path / "old.csv"
    frame.to_csv(old, index=False)
    refused = _cli("analyze", "--trials", str(old), "--out", str(tmp_path / "o"))
    assert refused.returncode == 2 and "no status column" in refused.stderr
    assert "--include-incomplete" in refused.stderr
    ok = _cli("analyze", "--trials", str(old), "--out", str(tmp_path / "o"), "--json",
              "--include-incomplete")  # fmt: skip
    assert ok.returncode == 0, ok.stderr
    assert json.loads(ok.stdout)["sample"]["incomplete_included"] == {"status unknown": 1}


def _per_participant(long: pd.DataFrame, setting: str) -> dict[str, np.ndarray]:
    """Each participant's pass % (one value each) per robot, from the long export."""
    own = long if setting == "all" else long[long["setting"] == setting]
    pct = own.assign(pct=100.0 * own["passed"]).pivot_table(
        index="participant", columns="condition", values="pct", aggfunc="mean"
    )
    return {c: pct[c].dropna().to_numpy() for c in pct.columns}


def test_a_two_robot_between_subject_study_gets_its_robot_comparison(site, tmp_path, new_page,
                                                                      shots):  # fmt: skip
    """Bots take a between-subject study with two robots; the analysis compares the robots
    (Mann-Whitney, Welch's t, mixed ANOVA, each as scipy and pingouin compute them) and the
    report shows it."""
    _make(site.db_url, StudyConfig(name="two", settings=["highway", "intersection"],
                                   trials_per_setting=4, conditions=TWO_ROBOTS))  # fmt: skip
    tally = run_bots(site.url, "two", 16, 4, "random", seed=11)
    assert tally["completed"] == 16 and tally["errors"] == 0
    done = _cli("analyze", "--db", site.db_url, "--study", "two", "--out", str(shots), "--json")
    assert done.returncode == 0, done.stderr
    results = json.loads(done.stdout)
    assert results["summary"]["design"] == "between"
    rows = results["between_subjects"]
    assert [(r["setting"], r["test"]) for r in rows] == [
        (s, t) for s in ("highway", "intersection", "all") for t in ("mann_whitney", "welch_t")
    ]
    long = load.trials(site.db_url, "two")
    for r in rows:
        groups = _per_participant(long, r["setting"])
        x, y = groups[r["a"]], groups[r["b"]]
        assert (r["a"], r["b"], r["n_a"], r["n_b"]) == ("noise", "stackelberg", 8, 8)
        assert r["measure"] == "pass %" and r["a_mean"] == pytest.approx(x.mean())
        if r["test"] == "mann_whitney":
            ref = sps.mannwhitneyu(x, y, method="asymptotic", use_continuity=False)
            assert r["statistic"] == pytest.approx(ref.statistic)
            assert r["pvalue_asymptotic"] == pytest.approx(ref.pvalue)
            assert r["method"] == "exact" and 0 < r["pvalue"] <= 1
        elif r.get("note") is None:
            ref = sps.ttest_ind(x, y, equal_var=False)
            assert r["statistic"] == pytest.approx(ref.statistic)
            assert (r["df"], r["pvalue"]) == (pytest.approx(ref.df), pytest.approx(ref.pvalue))
    mixed = results["mixed_anova"]
    assert [(m["group"], m["source"]) for m in mixed] == [
        (s, e) for s in ("highway", "intersection", "all")
        for e in ("robot", "interaction", "robot x interaction")
    ]  # fmt: skip
    hw = long[long["setting"] == "highway"].assign(pct=lambda f: 100.0 * f["passed"])
    ref = pg.mixed_anova(hw, dv="pct", between="condition", within="interaction",
                         subject="participant")  # fmt: skip
    for m, (_, want) in zip(mixed[:3], ref.iterrows(), strict=True):
        assert m["statistic"] == pytest.approx(want["F"])
        assert (m["df1"], m["df2"]) == (want["DF1"], want["DF2"])
        assert m["pvalue"] == pytest.approx(want["p_unc"])

    page = new_page(width=1280, height=1000)
    page.goto((shots / "report.html").as_uri())
    section = page.locator("#between")
    expect(section).to_have_text("Between robots (each participant met one robot)")
    expect(page.locator("table", has_text="Mann-Whitney U test between robots").locator(
        "tr")).to_have_count(1 + 3)  # fmt: skip
    expect(page.locator("table", has_text="Welch's t-test between robots").locator("tr")) \
        .to_have_count(1 + 3)  # fmt: skip
    expect(page.locator("table", has_text="Mixed ANOVA").locator("tr")).to_have_count(1 + 9)
    expect(page.locator(".between svg.bars rect.bar")).to_have_count(2 * 3)
    assert page.errors == []
    page.locator("#between").scroll_into_view_if_needed()
    page.screenshot(path=str(shots / "between-report.png"), full_page=True)


def test_small_sample_warnings_reach_the_cli_the_json_and_the_report(site, tmp_path, new_page,
                                                                    shots):  # fmt: skip
    """Two participants meet both robots: t(1), two-pair Wilcoxons and an F with one error
    df are each printed, stored and shown with their warning."""
    config = StudyConfig(name="tiny", settings=["highway"], trials_per_setting=3,
                         conditions=TWO_ROBOTS, within=["stackelberg", "noise"])  # fmt: skip
    _make(site.db_url, config)
    tally = run_bots(site.url, "tiny", 2, 2, "random", seed=5)
    assert tally["completed"] == 2
    text = _cli("analyze", "--db", site.db_url, "--study", "tiny", "--out", str(shots))
    assert text.returncode == 0, text.stderr
    results = json.loads((shots / "results.json").read_text())
    tested = [r for r in results["paired_t_first_last"] if r.get("apa")]
    assert tested and all(r["df"] == 1 for r in tested)
    for r in tested:
        assert "only 1 error degrees of freedom (below 5)" in r["warning"]
        assert f"{r['apa']}  [warning: {r['warning']}]" in text.stdout
    for r in results["wilcoxon_first_last"]:
        if r.get("apa"):
            assert r["n"] <= 2 and "fewer than 6" in r["warning"]
    for r in results["anova"]:
        if r.get("apa"):
            assert r["df2"] == 1 and "below 5" in r["warning"]
    warned = [r for t in paper.WARNED for r in results[t] if r.get("warning")]
    assert len(results["warnings"]) == len(warned) > 0
    assert f"{len(warned)} test(s) warned as too small" in text.stdout

    page = new_page(width=1280, height=1000)
    page.goto((shots / "report.html").as_uri())
    callout = page.locator("#warnings")
    expect(callout.locator("h2")).to_have_text(
        f"{len(warned)} tests too small to read at face value"
    )
    expect(callout.locator("li")).to_have_count(len(warned))
    t_table = page.locator("table", has_text="Paired t-test of lane progress")
    expect(t_table.locator("td.warn", has_text="error degrees of freedom")).to_have_count(
        len(tested)
    )
    page.screenshot(path=str(shots / "warnings.png"), full_page=True)


def test_one_nonzero_pair_gets_the_exact_p_of_one_with_spss_z_beside_it():
    """The issue's Z = -1.00, p = .317 from one participant who changed: exactly, p = 1."""
    rows = [
        {"participant": p, "condition": "stackelberg", "setting": "highway", "interaction": i,
         "trial": i, "excluded": 0, "passed": int(p == 1 and i == 3), "lane_progress_m": 40.0}
        for p in range(1, 6) for i in (1, 2, 3)
    ]  # fmt: skip
    (row,) = paper.first_vs_last(pd.DataFrame(rows), "passed", "wilcoxon")
    assert (row["pairs"], row["n"], row["method"]) == (5, 1, "exact")
    assert row["pvalue"] == pytest.approx(sps.wilcoxon([0], [1], method="exact").pvalue)
    assert row["pvalue"] == 1.0 and row["z"] == pytest.approx(-1.0)
    assert row["pvalue_asymptotic"] == pytest.approx(0.3173, abs=1e-4)
    assert row["apa"] == "Z = -1.00, p = 1.000 (exact)"
    assert "only 1 non-zero pair" in row["warning"]
