"""`influence simulate`, `influence train-bc` and simulated humans as bots, end to end."""

from __future__ import annotations

import json
import subprocess
import sys

import pandas as pd
import pytest

from server.bots import run_bots
from server.humans.cloning import ClonedPolicy
from server.store.db import make_engine, session_factory, transaction
from server.study.config import StudyConfig
from tests.studies import create_open_study

SMALL = [
    "--robots",
    "stackelberg,belief-entropy",
    "--humans",
    "memory,bc-last4",
    "--interactions",
    "3",
    "--seed",
    "5",
    "--quiet",
]


def cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "server.cli", *args], capture_output=True, text=True, timeout=600
    )


def test_the_same_seed_reproduces_results_json_in_one_process_or_several(tmp_path):
    one = cli("simulate", *SMALL, "--processes", "1", "--out", str(tmp_path / "a"), "--json")
    two = cli("simulate", *SMALL, "--processes", "2", "--out", str(tmp_path / "b"), "--json")
    assert one.returncode == 0 and two.returncode == 0, one.stderr + two.stderr
    a, b = json.loads(one.stdout), json.loads(two.stdout)
    assert a.pop("wall_s") >= 0 and b.pop("wall_s") >= 0  # the only field that may differ
    assert a == b
    pairs = {(p["robot"], p["human"]): p for p in a["pairs"]}
    assert set(pairs) == {
        (r, h) for r in ("stackelberg", "belief-entropy") for h in ("memory", "bc-last4")
    }
    assert all(
        p["n"] == 3 and p["lane_progress_px_mean"] == pytest.approx(5 * p["lane_progress_m_mean"])
        for p in pairs.values()
    )
    assert [x["human"] for x in a["anova"]] == ["memory", "bc-last4"]
    assert {"F", "df1", "df2", "p", "p_gg"} <= set(a["anova"][0])
    assert {(c["human"], c["a"], c["b"]) for c in a["posthoc"]} == {
        ("memory", "belief-entropy", "stackelberg"),
        ("bc-last4", "belief-entropy", "stackelberg"),
    }
    svg = (tmp_path / "a" / "figure4.svg").read_text()
    assert svg.startswith("<svg") and svg.count('class="bar"') == 4
    interactions = pd.read_csv(tmp_path / "a" / "interactions.csv")
    assert len(interactions) == 12


def _export(url: str, study: str, path) -> pd.DataFrame:
    assert cli("export", "--db", url, "--study", study, "--out", str(path)).returncode == 0
    return pd.read_csv(path).drop(columns=["answered_at"])


def test_a_run_stored_in_sqlite_and_in_postgresql_exports_the_same_rows(tmp_path, pg_url):
    lite = f"sqlite:///{tmp_path / 'sim.db'}"
    for url in (lite, pg_url):
        r = cli("simulate", *SMALL, "--db", url, "--study", "run", "--out", str(tmp_path / "o"))
        assert r.returncode == 0, r.stderr
    a, b = _export(lite, "run", tmp_path / "a.csv"), _export(pg_url, "run", tmp_path / "b.csv")
    pd.testing.assert_frame_equal(a, b)
    assert len(a) == 12 and set(a["external_id"]) == {"sim:memory", "sim:bc-last4"}
    assert set(a["condition"]) == {"stackelberg", "belief-entropy"}
    # The stored run reads like any study: analyse it per human type, blocked by interaction.
    r = cli(
        "analyze",
        "--db",
        lite,
        "--study",
        "run",
        "--group",
        "human",
        "--subject",
        "interaction",
        "--out",
        str(tmp_path / "rep"),
        "--json",
    )
    assert r.returncode == 0, r.stderr
    reported = {x["group"]: x["statistic"] for x in json.loads(r.stdout)["anova"]}
    simulated = json.loads((tmp_path / "o" / "results.json").read_text())
    assert reported == pytest.approx({x["human"]: x["F"] for x in simulated["anova"]})
    # A second run under the same name is refused before it starts.
    again = cli("simulate", *SMALL, "--db", lite, "--study", "run")
    assert again.returncode == 2 and "exists already" in again.stderr
    # Cloning learns from the stored trajectories.
    model = tmp_path / "bc.json"
    r = cli(
        "train-bc", "--db", lite, "--study", "run", "--interactions", "first:2", "--out", str(model)
    )
    assert r.returncode == 0, r.stderr
    policy = ClonedPolicy.load(model)
    assert policy.meta["synthetic"] is False and policy.meta["trajectories"] == 2 * 2 * 2


def test_bad_requests_are_refused_with_a_message(tmp_path):
    r = cli(
        "simulate",
        "--robots",
        "stackelberg,teleporter",
        "--humans",
        "memory",
        "--quiet",
        "--out",
        str(tmp_path / "x"),
    )
    assert r.returncode == 2 and "unknown robot 'teleporter'" in r.stderr
    r = cli("simulate", "--humans", "psychic", "--quiet", "--out", str(tmp_path / "x"))
    assert r.returncode == 2 and "unknown human 'psychic'" in r.stderr
    r = cli("train-bc", "--interactions", "middle:3", "--synthetic", "--out", str(tmp_path / "m"))
    assert r.returncode == 2 and "first:N or last:N" in r.stderr
    db = f"sqlite:///{tmp_path / 'online.db'}"
    engine = make_engine(db)
    from server.store.db import migrate

    migrate(db)
    with transaction(session_factory(engine)) as s:
        create_open_study(s, StudyConfig(name="online", trials_per_setting=1))
    engine.dispose()
    r = cli("train-bc", "--db", db, "--study", "online", "--out", str(tmp_path / "m"))
    assert r.returncode == 2 and "no complete stored highway trajectories" in r.stderr
    assert not (tmp_path / "m").exists()


@pytest.mark.parametrize("db_url", ["sqlite"], indirect=True)
def test_every_simulated_human_takes_the_online_study_as_a_bot(live):
    engine = make_engine(live.db_url)
    with transaction(session_factory(engine)) as s:
        create_open_study(s, StudyConfig(name="bots", trials_per_setting=2))
    engine.dispose()
    for policy in ("stackelberg", "memory", "belief", "bc-first4", "bc-last4"):
        tally = run_bots(live.url, "bots", 1, 1, policy, seed=1)
        assert tally["completed"] == 1 and tally["errors"] == 0, (policy, tally)
        assert tally["trials"] == 6
