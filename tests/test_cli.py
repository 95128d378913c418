"""The ``influence`` command as a user runs it."""

import json
import subprocess
import sys

import pytest

from server import __version__
from server.bots import free_port


def influence(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "server.cli", *args], capture_output=True, text=True, check=check
    )


def test_help_lists_the_subcommands():
    out = influence("--help").stdout
    for sub in ("demo", "scenarios", "bench"):
        assert sub in out


def test_every_command_family_module_registers_its_commands_beside_their_handlers():
    import pkgutil

    import server.cli as cli

    modules = {m.name for m in pkgutil.iter_modules(cli.__path__)} - {"common", "__main__"}
    assert modules == {f.__name__.rsplit(".", 1)[1] for f in cli.FAMILIES}
    parser = cli.build_parser()
    commands = parser._subparsers._group_actions[0].choices  # type: ignore[union-attr]
    for name, command in commands.items():
        # Each command's handler lives in the module that registered it.
        handlers = {command.get_default("func")} - {None}
        if not handlers:  # a command of subcommands (admin, study): each has its own
            sub = command._subparsers._group_actions[0].choices  # type: ignore[union-attr]
            handlers = {c.get_default("func") for c in sub.values()}
        for handler in handlers:
            assert handler.__module__ in {f.__name__ for f in cli.FAMILIES}, (name, handler)


def test_study_actions_are_subcommands_that_refuse_other_actions_options(tmp_path):
    db = f"sqlite:///{tmp_path / 's.db'}"
    listed = influence("study", "list", "--db", db)
    assert listed.returncode == 0
    wrong = influence("study", "open", "demo", "--config", "x.json", "--db", db, check=False)
    assert wrong.returncode == 2 and "unrecognized arguments: --config" in wrong.stderr
    unknown = influence("study", "show", "nope", "--db", db, check=False)
    assert unknown.returncode == 2 and "no study named 'nope'" in unknown.stderr
    no_config = influence("study", "create", "--db", db, check=False)
    assert no_config.returncode == 2 and "--config" in no_config.stderr


def test_settings_planners_and_bot_policies_are_the_registries_choices():
    cases = [
        (("simulate", "--setting", "moon"), "highway"),
        (("audit", "--planner", "greedy"), "belief-entropy"),
        (("bots", "demo", "--policy", "psychic"), "outcome-learner"),
        (("train-bc", "--synthetic", "--setting", "moon", "--out", "x.json"), "roundabout"),
    ]
    for args, listed in cases:
        refused = influence(*args, check=False)
        assert refused.returncode == 2 and "invalid choice" in refused.stderr, args
        assert listed in refused.stderr, args  # the registry's names are offered


def test_version():
    assert influence("--version").stdout.strip() == f"influence-study {__version__}"


def test_demo_prints_one_outcome_per_scenario():
    rows = json.loads(influence("demo", "--json").stdout)
    assert {r["scenario"] for r in rows} == {"highway", "intersection", "roundabout", "drone"}
    for r in rows:
        assert r["lane_progress_px"] == pytest.approx(
            r["lane_progress_m"] * (60 if r["scenario"] == "drone" else 5)
        )
    table = influence("demo").stdout
    assert "highway" in table and "progress m" in table


def test_scenarios_prints_geometry_and_refuses_unknown_names():
    data = json.loads(influence("scenarios", "highway").stdout)
    assert data["ppm"] == 5.0 and data["world"] == [120.0, 120.0]
    bad = influence("scenarios", "merge", check=False)
    assert bad.returncode == 2 and "unknown scenario 'merge'" in bad.stderr


def test_bench_sim_reports_both_simulators_agreeing():
    out = influence(
        "bench", "sim", "--json", "--batch", "512", "--steps", "10", "--baseline-worlds", "8"
    )
    result = json.loads(out.stdout)
    for key in ("batched_joint_steps_per_s", "baseline_joint_steps_per_s", "ratio"):
        assert result[key] > 0
    # The baseline does the same work: its final states agree with ours to rounding.
    assert result["max_abs_final_state_diff_vs_baseline"] < 1e-9


def test_serve_refuses_a_scheduler_it_cannot_reach_before_serving_anything(tmp_path):
    port = str(free_port())
    done = subprocess.run(
        [sys.executable, "-m", "server.cli", "serve", "--db", f"sqlite:///{tmp_path / 's.db'}",
         "--port", port, "--scheduler", f"tcp://127.0.0.1:{free_port()}"],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert done.returncode == 2
    assert "error: cannot reach the Dask scheduler at tcp://127.0.0.1:" in done.stderr
    assert not (tmp_path / "s.db").exists()  # refused before migrating anything
    bad = subprocess.run(
        [sys.executable, "-m", "server.cli", "serve", "--beat-s", "5", "--dead-after-s", "6",
         "--db", f"sqlite:///{tmp_path / 's.db'}", "--port", port],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert bad.returncode == 2 and "at least two heartbeats" in bad.stderr


def test_bench_trial_measures_the_baseline_beside_todays_paths_on_the_same_trials():
    from bench.trial import PLANNERS, run

    result = run(seeds=1, waiting=(1, 4), planners=("noise",), progress=False)
    rows = result["per_trial"]
    assert [r["planner"] for r in rows] == list(PLANNERS)
    for r in rows:
        assert r["trials"] == 3
        assert r["ratio"] == pytest.approx(r["ms_per_trial"] / r["baseline_ms_per_trial"], 0.01)
    assert [(r["planner"], r["waiting"]) for r in result["lockstep"]] == [
        ("noise", 1),
        ("noise", 4),
    ]
    for r in result["lockstep"]:
        assert r["trials_per_core_s"] == pytest.approx(1000 / r["ms_per_trial"], 0.01)
    # Every clip and outcome of today's paths is the baseline's (three states a trial).
    assert result["mismatches"] == 0
