"""The bank of trials, studies of learners simulated from it, and the ABC-SMC fit."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from analysis import calibration as cal
from server import humans
from server.bots import run_bots
from server.humans import learners
from server.humans.population import Person, load
from server.sim import scenarios
from server.study import bank
from server.study.trial import TrialSpec, run_clip, run_outcome
from tests.studies import open_now

SHIPPED = bank.load(cal.BANK_FILE)
PERSON = Person(m0=0.55, kappa=3.0, beta=0.1, recency=0.8, loss=-100.0, spread=0.25)


def test_the_papers_wilcoxon_z_is_the_count_of_changes_to_the_digit():
    pooled = cal.wilcoxon_of_changes(49, 6, 135 - 55)
    roundabout = cal.wilcoxon_of_changes(8, 4, 45 - 12)
    assert round(pooled.z, 3) == -5.798 and pooled.pvalue < 0.001
    assert round(roundabout.z, 3) == -1.155 and round(roundabout.pvalue, 3) == 0.248
    targets = {t.name: t.value for t in cal.PAPER}
    assert targets["online.hw+int.up"] * 90 == pytest.approx(49 - 8)
    assert targets["online.hw+int.down"] * 90 == pytest.approx(6 - 4)
    assert targets["inperson.pooled.dz"] == pytest.approx(5.952 / math.sqrt(30))


@pytest.mark.parametrize("key", sorted(SHIPPED))
def test_the_shipped_bank_is_what_the_simulator_gives_today(key):
    # A bank is only as good as its trials: the first two of each, simulated afresh.
    b = SHIPPED[key]
    assert len(b) == cal.BANK_SEEDS and b.seeds.tolist() == list(range(cal.BANK_SEEDS))
    for i in (0, 1):
        row = bank.bank_trial(b.setting, b.planner, b.params, int(b.seeds[i]))
        assert row["intent_yield"] == pytest.approx(b.intent_yield[i])
        assert row["intent_pass"] == pytest.approx(b.intent_pass[i])
        for choice in ("yield", "pass"):
            for field in bank.OUTCOME_FIELDS:
                assert row[choice][field] == pytest.approx(
                    b.outcomes[choice][field][i], nan_ok=True
                ), (choice, field)


@pytest.mark.parametrize("setting", ["highway", "drone"])
def test_a_banked_study_applies_each_learners_own_rules(setting):
    # What the vectorised study does with a banked trial is what the learner itself does
    # with the trial as it happened: the same pass probability, the same update.
    sc = scenarios.get(setting)
    name = "threshold-learner" if setting == "drone" else "outcome-learner"
    human = humans.make(name, sc, person=PERSON)
    people = bank.People.of([PERSON])
    row = bank.bank_trial(setting, "stackelberg", {}, 3)
    spec = TrialSpec(setting, "stackelberg", {}, 3, None)
    clip = run_clip(spec)
    memory = human.initial_memory()
    minds = bank.Minds.fresh(people, len(human.grid) if setting == "drone" else None)
    for choice in ("pass", "yield", "pass"):
        p_class = human.pass_probability(memory, clip.states[-1], sc.clip_steps)
        if setting == "drone":
            prior = learners.radius_prior(
                human.grid, human.r_prior, people.m0, people.kappa, people.spread
            )
            m = learners.radius_belief(prior + minds.radius, human.grid, row["r_need"], 0.25)
        else:
            m = learners.outcome_belief(0.55, 3.0, minds.gave_way, minds.held_on)
        p_bank = learners.pass_probability(m, row["intent_yield"], row["intent_pass"], 0.1, -100)
        assert p_class == pytest.approx(float(p_bank[0] if np.ndim(p_bank) else p_bank))
        outcome = run_outcome(spec, clip, choice)
        memory = human.end_interaction({**memory, "chose": choice}, outcome.states)
        got = row[choice]
        minds.gave_way, minds.held_on = learners.outcome_counts(
            minds.gave_way, minds.held_on, np.array([choice == "pass"]), got["worked"], 0.8
        )
        if setting == "drone":
            lik = learners.radius_loglik(human.grid, got["radius_kind"], got["radius_m"], 0.25)
            minds.radius = 0.8 * minds.radius + lik
    assert (memory["gave_way"], memory["held_on"]) == pytest.approx(
        (float(minds.gave_way[0]), float(minds.held_on[0]))
    )


def test_learners_learn_from_a_bank_in_which_passing_works():
    b = SHIPPED["intersection/stackelberg"]
    assert b.outcomes["pass"]["worked"].mean() > 0.9
    people = bank.People.of(load().draw(np.random.default_rng(0), 2000))
    results, minds = bank.simulate([(b, 12)], people, np.random.default_rng(1))
    rate = results["passed"].mean(axis=0)
    assert rate[-3:].mean() > rate[:3].mean() + 0.05
    # Only a pass is evidence: those who never passed learned nothing.
    never = ~results["passed"].any(axis=1)
    assert never.any() and (minds.gave_way[never] == 0).all()
    assert (minds.held_on[never] == 0).all()
    sure = bank.People.of([Person(1 - 1e-6, 1e6, 1.0, 1.0, -100.0, 0.25)] * 200)
    never_trust = bank.People.of([Person(1e-6, 1e6, 1.0, 1.0, -100.0, 0.25)] * 200)
    assert bank.simulate([(b, 5)], sure, np.random.default_rng(2))[0]["passed"].all()
    assert not bank.simulate([(b, 5)], never_trust, np.random.default_rng(2))[0]["passed"].any()


def test_calibration_recovers_known_parameters_from_a_study_of_45_simulated_with_them():
    truth = {"m0.mean": 0.55, "m0.concentration": 10.0, "kappa.median": 2.0, "beta.median": 0.1}
    base = load()
    design = cal.Design(online=45)
    sim = cal.simulate_study(
        base.with_hyper(truth), SHIPPED, design, np.random.default_rng(5), ("online",)
    )
    targets = [
        cal.Target(k, v, "45 simulated people")
        for k, v in sim.items()
        if not k.startswith(("online.hw+int", "online.pooled"))
    ]
    f = cal.fit(targets, base, SHIPPED, design, seed=3, population_size=150, generations=5)
    got = f.summary()
    for name in ("m0.mean", "kappa.median", "beta.median"):
        assert got[name]["low"] <= truth[name] <= got[name]["high"], (name, got[name])
    # The data say something: each 90% interval is narrower than the prior's.
    for name in ("m0.mean", "beta.median"):
        lo, hi, log = cal.HYPER[name]
        prior = np.log(hi / lo) if log else hi - lo
        width = got[name]["high"] - got[name]["low"]
        assert (np.log(got[name]["high"] / got[name]["low"]) if log else width) < 0.9 * prior


def _long_export(choices: np.ndarray, progress: np.ndarray) -> pd.DataFrame:
    """A long export of ``P`` participants x 12 interactions in each setting."""
    rows = []
    for s, setting in enumerate(cal.DRIVING):
        for p in range(choices.shape[1]):
            for k in range(choices.shape[2]):
                rows.append({"participant": p, "setting": setting, "interaction": k + 1,
                             "passed": int(choices[s, p, k]), "excluded": 0, "complete": 1,
                             "lane_progress_m": float(progress[s, p, k])})  # fmt: skip
    return pd.DataFrame(rows)


def test_a_studys_targets_are_its_completed_participants_summaries():
    rng = np.random.default_rng(0)
    choices = rng.random((3, 6, 12)) < np.linspace(0.1, 0.6, 12)
    progress = rng.normal(40, 5, (3, 6, 12))
    data = _long_export(choices, progress)
    # One more participant who stopped after 5 interactions, and one excluded: left out.
    quitter = data[(data.participant == 0) & (data.interaction <= 5)].assign(participant=99)
    excluded = data[data.participant == 1].assign(participant=98, excluded=1, passed=1)
    targets, design = cal.study_targets(pd.concat([data, quitter, excluded]))
    got = {t.name: t.value for t in targets}
    assert design.online == 6 and design.interactions == 12
    hw = choices[0]
    assert got["online.highway.pass.1"] == pytest.approx(hw[:, 0].mean())
    assert got["online.highway.pass.12"] == pytest.approx(hw[:, -1].mean())
    assert got["online.highway.up"] == pytest.approx(np.mean(~hw[:, 0] & hw[:, -1]))
    assert got["online.roundabout.progress.last"] == pytest.approx(progress[2, :, -1].mean())
    with pytest.raises(ValueError, match="at least 2 participants"):
        cal.study_targets(data[data.participant == 0])


def test_the_calibrate_command_refuses_what_it_cannot_do(tmp_path):
    def run(*argv: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run([sys.executable, "-m", "server.cli", "calibrate", *argv],
                              capture_output=True, text=True)  # fmt: skip

    out = str(tmp_path / "p.json")
    both = run("--out", out, "--study", "x", "--from", "x.csv")
    assert both.returncode == 2 and "not both" in both.stderr
    bad = run("--out", out, "--generations", "0")
    assert bad.returncode == 2 and "at least 1" in bad.stderr
    (tmp_path / "base.json").write_text("{}")
    base = run("--out", out, "--base", str(tmp_path / "base.json"))
    assert base.returncode == 2 and "not a population file" in base.stderr
    assert not (tmp_path / "p.json").exists()


def test_a_study_filled_by_bots_of_known_people_calibrates_from_its_own_data(admin, live, tmp_path):
    # Eight outcome-learner bots of a known population take a short study; the study's
    # export gives the targets their own confirmed choices give, and calibrate --study fits.
    config = {"name": "pilot", "trials_per_setting": 4, "seed": 3}
    assert admin.post("/api/admin/studies", json=config).status_code == 201
    open_now(live.db_url, "pilot")
    population = tmp_path / "people.json"
    load().with_hyper({"m0.mean": 0.5}).save(population)
    tally = run_bots(live.url, "pilot", 8, 4, "outcome-learner", seed=2, in_order=True,
                     population=str(population), acks=True)  # fmt: skip
    assert tally["completed"] == 8 and tally["errors"] == 0
    from analysis import load as loading

    trials = loading.trials(live.db_url, "pilot")
    targets, design = cal.study_targets(trials)
    assert design.online == 8 and design.interactions == 4
    got = {t.name: t.value for t in targets}
    passes = sum(c["choice"] == "pass" for c in tally["confirmed"])
    rates = [v for k, v in got.items() if ".pass." in k]
    assert sum(rates) * 8 == pytest.approx(passes)
    out = tmp_path / "fitted.json"
    done = subprocess.run(
        [sys.executable, "-m", "server.cli", "calibrate", "--db", live.db_url, "--study",
         "pilot", "--out", str(out), "--population-size", "40", "--generations", "2",
         "--json", "--quiet"],
        capture_output=True, text=True,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout)
    assert report["targets_from"] == "8 completed participants"
    assert {r["name"] for r in report["beside"]} == set(got)
    assert load(out).fit["parameters"].keys() == cal.HYPER.keys()
