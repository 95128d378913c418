"""Positive controls and power: the analysis finds a planted effect at the rate theory says,
stays at alpha under the null, and the fast path makes the trials the server does."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
from statsmodels.stats.power import TTestPower

from analysis import load, paper
from analysis import power as pw
from analysis.calibration import wilcoxon_of_changes
from bench.served import STARTUP_S
from server.bots import free_port, run_bots, spawn_server, wait_until_up
from server.humans.planted import PRESETS, Planted, Trend, parse
from server.store.db import make_engine, migrate, session_factory, transaction
from server.study.config import ConditionConfig, StudyConfig
from tests.studies import create_open_study


def _rate(rows: list[dict], setting: str, test: str = "wilcoxon") -> dict:
    return next(r for r in rows if r["setting"] == setting and r["test"] == test)


def _within(row: dict, value: float) -> bool:
    """``value`` inside the row's 99% Clopper-Pearson interval: several such checks per test,
    each at 99%, keep a test whose claim is true from failing on a seed's bad luck."""
    low, high = pw.clopper_pearson(row["detections"], row["replicates"], 0.99)
    return low <= value <= high


def test_a_planted_spec_reads_per_setting_trends_presets_and_refuses_what_it_cannot_read():
    spec = parse("highway,intersection:a=-1.4,b=0.12;roundabout:a=0.4,b=0.04")
    assert spec.trend("highway") == spec.trend("intersection") == Trend(-1.4, 0.12)
    assert spec.trend("roundabout") == Trend(0.4, 0.04)
    assert parse("learning") == spec and parse(spec.text()) == spec
    assert parse("a=-1,b=0").trend("anything") == Trend(-1.0, 0.0)
    assert parse("d=0.76") == Planted({}, d=0.76)
    assert parse(PRESETS["reversed"]).trend("highway").b == -0.12
    for bad, says in [("a=1", "needs both"), ("a=x,b=1", "not a number"), ("z=1", "key=value"),
                      ("", "empty"), ("hw:d=1", "only a pass trend"), ("a=nan,b=0", "finite"),
                      ("hw:a=0,b=0;hw:a=1,b=0", "twice")]:  # fmt: skip
        with pytest.raises(ValueError, match=says):
            parse(bad)
    with pytest.raises(ValueError, match="no pass trend for 'intersection'"):
        pw.design_of("online", None, 45, parse("highway:a=0,b=0"))


def test_the_exact_wilcoxon_power_counts_the_outcomes_the_test_itself_rejects():
    """Enumerated power, against the test run on every count of rising and falling pairs
    (its p computed as the analysis computes it: exact at these n)."""
    n, up, down = 10, 0.45, 0.1  # at n = 9 the exact test's power is just under .1
    total = 0.0
    from math import comb

    for u in range(n + 1):
        for v in range(n + 1 - u):
            if u + v == 0:
                continue
            w = wilcoxon_of_changes(u, v, n - u - v, paper.WILCOXON_METHOD)
            if w.pvalue < 0.05 and u > v:
                total += (
                    comb(n, u) * comb(n - u, v) * up**u * down**v * (1 - up - down) ** (n - u - v)
                )
    assert pw.changes_wilcoxon_power(up, down, n) == pytest.approx(total, abs=1e-12)
    assert total > 0.1


def test_the_paired_t_power_is_the_noncentral_t_that_statsmodels_computes():
    ours = pw.paired_t_power(0.76, 10)
    theirs = TTestPower().power(effect_size=0.76, nobs=10, alpha=0.05, alternative="two-sided")
    assert ours == pytest.approx(theirs, abs=2e-3)  # theirs adds the other tail's ~1e-4
    assert ours == pytest.approx(0.58, abs=0.01)


def test_under_the_null_the_pooled_wilcoxon_rejects_at_alpha():
    design = pw.design_of("online", None, 45, parse("null"))
    rows = pw.rates(design, pw.run(design, 120, seed=1))
    pooled = _rate(rows, "all")
    assert pooled["direction"] == "either"
    assert pooled["ci"][0] <= 0.05 <= pooled["ci"][1]
    for setting in ("highway", "roundabout"):
        r = _rate(rows, setting)
        assert _within(r, r["analytic"]), r
        assert r["analytic"] < 0.07


def test_planted_learning_is_detected_pooled_and_on_the_highway_at_the_exact_rate():
    design = pw.design_of("online", None, 45, parse("learning"))
    rows = pw.rates(design, pw.run(design, 120, seed=2))
    assert _rate(rows, "all")["rate"] >= 0.9
    for setting in ("highway", "intersection", "roundabout"):
        r = _rate(rows, setting)
        assert _within(r, r["analytic"]), r
    assert _rate(rows, "highway")["analytic"] == pytest.approx(0.8, abs=0.05)
    assert _rate(rows, "roundabout")["analytic"] == pytest.approx(0.15, abs=0.04)


def test_reversed_learning_is_detected_as_falling_and_never_as_rising():
    design = pw.design_of("online", None, 45, parse("reversed"))
    outcomes = pw.run(design, 30, seed=3)
    rows = pw.rates(design, outcomes)
    assert _rate(rows, "all")["direction"] == "higher:first"
    assert _rate(rows, "all")["rate"] >= 0.8
    rising = [o for o in outcomes if o[("wilcoxon", "stackelberg", "all")][1] == "higher:last"]
    assert len(rising) <= 1


def test_in_person_paired_t_at_n_10_detects_d_076_at_the_analytic_rate():
    design = pw.design_of("inperson", None, 10, parse("d=0.76"))
    rows = pw.rates(design, pw.run(design, 200, seed=4))
    highway = _rate(rows, "highway", "paired_t")
    assert highway["analytic"] == pytest.approx(pw.paired_t_power(0.76, 10))
    assert highway["ci"][0] <= highway["analytic"] <= highway["ci"][1]  # the 95%
    pooled = _rate(rows, "all", "paired_t")  # a driver's mean over 3 independent settings
    assert _within(pooled, pooled["analytic"])


def test_figure4_finds_a_planted_belief_entropy_offset_between_the_bonferroni_and_raw_powers():
    """Holm's step-down rejects at least what Bonferroni over the 6 pairs does and at most
    what an unadjusted t does: the detection rate lies between those two analytic powers."""
    found = pw.design_of("figure4", None, 20, parse("offset=-1"))
    rows = pw.rates(found, pw.run(found, 60, seed=5))
    be = next(r for r in rows if r["condition"] == "belief-entropy vs stackelberg")
    assert be["direction"] == "higher:stackelberg"
    d = 1 / np.sqrt(2)  # the offset is 1 SD of each robot's noise: the difference's SD is sqrt 2
    low, high = pw.clopper_pearson(be["detections"], be["replicates"], 0.99)
    assert high >= pw.paired_t_power(d, 20, 0.05 / 6) and low <= pw.paired_t_power(d, 20)
    assert be["rate"] > 0.4
    null = pw.design_of("figure4", None, 20, parse("offset=0"))
    rows = pw.rates(null, pw.run(null, 60, seed=5))
    assert _within(next(r for r in rows if r["test"] == "rm_anova"), 0.05)


# Cheap planning: the planted bots' choices do not depend on the clip.
CHEAP = {"horizon": 2, "ce_iterations": 0}
SMALL = StudyConfig(
    name="planted", trials_per_setting=2, seed=9,
    conditions=[ConditionConfig(name="a", params=CHEAP), ConditionConfig(name="b", params=CHEAP)],
)  # fmt: skip
# Everyone meets both robots, in the order (and setting order) the server balances.
SMALL_WITHIN = StudyConfig(
    name="planted", trials_per_setting=2, seed=9, within=["a", "b"],
    conditions=[ConditionConfig(name="a", params=CHEAP), ConditionConfig(name="b", params=CHEAP)],
)  # fmt: skip


@pytest.mark.parametrize(("config", "people"), [(SMALL, 8), (SMALL_WITHIN, 4)],
                         ids=["between", "within"])  # fmt: skip
def test_the_fast_path_makes_the_trials_and_results_that_planted_bots_leave_through_the_server(
    tmp_path, config, people
):
    db = f"sqlite:///{tmp_path / 'planted.db'}"
    migrate(db)
    engine = make_engine(db)
    with transaction(session_factory(engine)) as s:
        create_open_study(s, config)
    engine.dispose()
    spec, n, seed = "highway,intersection:a=-1,b=1.2;roundabout:a=0.2,b=0.6", 4, 17
    port = free_port()
    server = spawn_server(db, port)
    try:
        url = f"http://127.0.0.1:{port}"
        wait_until_up(url, timeout=STARTUP_S)
        bots_seed = pw.replicate_seed(seed, 0)
        got = run_bots(url, "planted", people, 3, "planted", bots_seed, in_order=True,
                       planted=spec)  # fmt: skip
    finally:
        server.terminate()
        server.wait(timeout=30)
    assert got["completed"] == people and got["errors"] == 0
    served = load.trials(db, "planted")
    design = pw.design_of("online", config, n, parse(spec))  # n per condition
    fast = pw.trials(design, bots_seed)
    order = served["participant"].rank(method="dense").astype(int)
    columns = ["condition", "setting", "trial", "interaction", "seed", "choice", "passed"]
    left = served.assign(arrival=order - 1)[["arrival", *columns]].astype(str)
    right = fast[["arrival", *columns]].astype(str)
    pd.testing.assert_frame_equal(left.reset_index(drop=True), right.reset_index(drop=True))
    assert set(fast["choice"]) == {"yield", "pass"}  # the draws decided something
    ours = paper.first_vs_last(fast, "passed", "wilcoxon")
    theirs = paper.first_vs_last(served, "passed", "wilcoxon")
    keep = ("condition", "setting", "pairs", "statistic", "z", "pvalue", "n", "direction")
    assert [{k: r.get(k) for k in keep} for r in ours] == [
        {k: r.get(k) for k in keep} for r in theirs
    ]
    assert any(r.get("pvalue") is not None for r in ours)
    assert pw.run(design, 1, seed) == [pw.analyse(design, served)]


def _power(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "server.cli", "power", *args],
                          capture_output=True, text=True, timeout=300)  # fmt: skip


def test_influence_power_gives_a_row_per_test_and_draws_the_curve_with_the_papers_n(tmp_path):
    done = _power("--design", "inperson", "--n", "10", "--replicates", "30", "--sweep",
                  "n=5,20", "--out", str(tmp_path), "--json", "--quiet")  # fmt: skip
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout)
    settings = {r["setting"] for r in result["tests"]}
    assert settings == {"highway", "intersection", "roundabout", "all"}
    for r in result["tests"]:
        assert {"setting", "test", "rate", "ci"} <= set(r)
        assert r["ci"][0] <= r["rate"] <= r["ci"][1] and r["replicates"] == 30
    assert sorted({r["n"] for r in result["curve"]}) == [5, 10, 20]
    svg = (tmp_path / "power.svg").read_text()
    assert "paper&#x27;s n = 10" in svg and svg.count("<circle") == 3
    assert json.loads((tmp_path / "power.json").read_text())["design"]["planted"] == "d=0.76"


@pytest.mark.parametrize(
    ("args", "says"),
    [
        (["--planted", "a=1"], "needs both"),
        (["--sweep", "m=3"], "--sweep takes"),
        (["--replicates", "0"], "--replicates"),
        (["--n", "1"], "--n must"),
        (["--study", "nowhere.json"], "no such file"),
        (["--planted", "null", "--population", "x.json"], "not both"),
    ],
)
def test_influence_power_refuses_bad_input_with_a_clear_error(args, says):
    done = _power(*args, "--quiet")
    assert done.returncode == 2 and says in done.stderr, done.stderr


def test_the_planted_draws_are_one_uniform_per_scored_trial_in_schedule_order():
    from server.humans.planted import PlantedPlayer, generator

    spec = parse("a=0,b=0")
    player = PlantedPlayer(spec, 3, 1)
    clips = [{"setting": "highway", "interaction": k, "attention": None} for k in (1, 2)]
    clips.insert(1, {"setting": "highway", "interaction": 0, "attention": "yield"})
    choices = [player.choose(c) for c in clips]
    u = generator(3, 1).random(2)
    assert choices == ["pass" if x < 0.5 else "yield" for x in (u[0],)] + ["yield"] + [
        "pass" if u[1] < 0.5 else "yield"
    ]
    assert np.all(pw.planted_online(StudyConfig(name="x"), spec, 1, 3)["passed"].isin([0, 1]))


def test_a_dask_cluster_gives_the_replicates_the_local_run_gives():
    distributed = pytest.importorskip("distributed")
    design = pw.design_of("online", None, 12, parse("learning"))
    local = pw.run(design, 6, seed=8, chunk=2)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True) as cluster:
        remote = pw.run(design, 6, seed=8, scheduler=cluster.scheduler_address, chunk=2)
    assert remote == local and len(local) == 6


def test_people_of_the_shipped_population_are_simulated_against_the_bank_and_learn_to_pass():
    from analysis import calibration as cal
    from server.humans.population import load as people

    banks = cal.banks_for(("online",), cal.BANK_FILE, cal.BANK_SEEDS)
    design = pw.design_of("online", None, 45, None, people(), banks)
    first = pw.run(design, 4, seed=6)
    assert pw.run(design, 4, seed=6) == first  # a replicate is a function of its seed
    rows = pw.rates(design, first)
    assert {r["test"] for r in rows} == {"wilcoxon", "paired_t"}  # lane progress is simulated
    pooled = _rate(rows, "all")
    assert pooled["direction"] == "higher:last" and pooled["detections"] >= 3
    data = pw.trials(design, pw.replicate_seed(6, 0))
    assert data.groupby("setting")["interaction"].max().to_dict() == {
        "highway": 12,
        "intersection": 12,
        "roundabout": 12,
    }
    assert data["participant"].nunique() == 45
