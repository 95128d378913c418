"""The simulation experiments at scale: the drone crossing, sweeps, and a Dask cluster."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest

from analysis import sweep
from server.humans.experiment import default_participants, run_all


def _strip(records):
    return [(x.robot, x.human, x.number, x.states, x.metrics, x.human_memory) for x in records]


def test_a_dask_cluster_gives_the_local_run_byte_for_byte():
    distributed = pytest.importorskip("distributed")
    robots, people = ["stackelberg", "belief-entropy"], ["memory", "belief"]
    local = run_all(robots, people, 3, 5, processes=2)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True) as cluster:
        remote = run_all(robots, people, 3, 5, scheduler=cluster.scheduler_address)
    assert _strip(remote) == _strip(local)
    assert json.dumps([x.metrics for x in remote]) == json.dumps([x.metrics for x in local])


def test_the_drone_crossing_reports_reverse_time_per_pair_and_the_papers_paired_test(tmp_path):
    out = subprocess.run(
        [sys.executable, "-m", "server.cli", "simulate", "--setting", "drone", "--interactions",
         "4", "--humans", "stackelberg,belief", "--out", str(tmp_path), "--json", "--quiet",
         "--processes", "1"],
        capture_output=True, text=True, check=True,
    )  # fmt: skip
    results = json.loads(out.stdout)
    assert results["setting"] == "drone" and results["robots"] == ["stackelberg", "belief-entropy"]
    for pair in results["pairs"]:
        assert pair["robot_reversed_s_mean"] >= 0.0 and "lane_progress_m_mean" in pair
    assert [r["human"] for r in results["reverse_time"]] == ["stackelberg", "belief"]
    for row in results["reverse_time"]:
        assert {"stackelberg_mean", "belief_entropy_mean"} <= set(row)
        assert ("t" in row and "df" in row and "p" in row) or row["note"]
    # Every pair's long-term test is there, not only the adaptive humans against Stackelberg.
    assert {(r["human"], r["robot"]) for r in results["long_term"]} == {
        (h, r) for h in ("stackelberg", "belief") for r in ("stackelberg", "belief-entropy")
    }


def test_sweep_specs_are_parsed_and_bad_ones_refused():
    axes = sweep.parse(["belief_lambda=0,10", "human_beta=0.5,inf"])
    assert axes == {"belief_lambda": [0, 10], "human_beta": [0.5, math.inf]}
    assert len(sweep.cells(axes)) == 4
    for bad, message in [
        (["belief_lambda"], "NAME=V1,V2"),
        (["nope=1,2"], "unknown planner parameters: nope"),
        (["human_beta=0"], "human_beta must be positive"),
        (["human_beta=1", "human_beta=2"], "twice"),
    ]:
        with pytest.raises(ValueError, match=message):
            sweep.parse(bad)


def test_verdicts_count_the_human_types_for_which_each_claim_holds():
    highway = {
        "long_term": [
            {
                "human": "memory",
                "robot": "stackelberg",
                "first_mean": 20,
                "last_mean": 30,
                "p": 0.01,
            },
            {
                "human": "belief",
                "robot": "stackelberg",
                "first_mean": 20,
                "last_mean": 21,
                "p": 0.4,
            },
            {"human": "memory", "robot": "noise", "first_mean": 20, "last_mean": 40, "p": 0.001},
        ],
        "belief_entropy": [
            {"human": "memory", "than": "stackelberg", "significantly_lower": True},
            {"human": "memory", "than": "noise", "significantly_lower": True},
            {"human": "belief", "than": "stackelberg", "significantly_lower": True},
            {"human": "belief", "than": "noise", "significantly_lower": False},
        ],
    }
    drone = {"reverse_time": [
        {"human": "belief", "stackelberg_mean": 2.0, "belief_entropy_mean": 1.0, "p": 0.02},
        {"human": "memory", "stackelberg_mean": 1.0, "belief_entropy_mean": 2.0, "p": 0.02},
    ]}  # fmt: skip
    v = sweep.verdicts(highway, drone)
    assert v["decay"] == {"share": 0.5, "holds_for": ["memory"], "of": ["memory", "belief"]}
    assert v["belief_entropy"]["share"] == 0.5 and v["belief_entropy"]["holds_for"] == ["memory"]
    assert v["reverse_time"]["holds_for"] == ["belief"]


def test_a_sweep_writes_a_map_and_a_table_per_claim(tmp_path):
    cells = [
        {"human_beta": b, "belief_lambda": lam,
         **{c: {"share": s, "holds_for": [], "of": ["a"]} for c in sweep.CLAIMS}}
        for b, lam, s in [(0.5, 0, 0.0), (0.5, 10, 1.0), (math.inf, 0, 0.5), (math.inf, 10, None)]
    ]  # fmt: skip
    axes = {"human_beta": [0.5, math.inf], "belief_lambda": [0, 10]}
    paths = sweep.write(cells, axes, tmp_path)
    for claim in sweep.CLAIMS:
        svg = paths[f"sweep_{claim}_svg"].read_text()
        assert svg.count('class="cell"') == 4 and 'data-value="n/a"' in svg
        lines = paths[f"sweep_{claim}"].read_text().splitlines()
        assert lines[0].startswith("human_beta,belief_lambda,share") and len(lines) == 5
        assert "inf" in lines[3]


def test_a_small_sweep_runs_every_cell_of_both_experiments():
    axes = {"belief_lambda": [0.0, 100.0]}
    jobs_seen = []

    def tick(n):
        jobs_seen.append(n)

    cells = sweep.run(axes, 2, 0, processes=1, progress=tick, drone_interactions=2)
    assert [c["belief_lambda"] for c in cells] == [0.0, 100.0]
    for c in cells:
        assert set(sweep.CLAIMS) <= set(c)
    car, foot = default_participants("highway"), default_participants("drone")
    per_cell = len(car[0]) * len(car[1]) * 2 + len(foot[0]) * len(foot[1]) * 2
    assert sum(jobs_seen) == 2 * per_cell
