"""A scenario is wholly data: one registered in a test-local module runs everywhere.

``tests/crossroads_scenario.py`` registers "crossroads" (the intersection
mirrored, under a new name and new words), and nothing else changes: an
online trial over HTTP, a live drive over the WebSocket and ``influence
simulate --setting`` run on it.
"""

from __future__ import annotations

import json

import numpy as np

from server import cli
from server.sim.agents import HUMAN
from server.store.db import make_engine, session_factory, transaction
from server.study.config import StudyConfig
from tests.crossroads_scenario import CROSSROADS
from tests.participant_client import Walker
from tests.realtime_helpers import (
    drive_at_full_throttle,
    make_study,
    participant,
    rows,
)
from tests.studies import create_open_study
from tests.test_realtime import NO_PRACTICE


def test_an_online_trial_over_http_runs_in_a_scenario_registered_by_a_test_module(live, http):
    engine = make_engine(live.db_url)
    with transaction(session_factory(engine)) as s:
        create_open_study(
            s, StudyConfig(name="crossing", settings=["crossroads"], trials_per_setting=2)
        )
    engine.dispose()
    geometry = http.get("/api/scenarios/crossroads").json()["scenario"]
    assert geometry["title"] == "Crossroads" and geometry["ground"] == "road"
    w = Walker(http, "crossing")
    w.qualify()
    clip = http.get(f"/api/p/{w.token}/trial").json()
    assert clip["setting"] == "crossroads"
    assert clip["choices"]["pass"] == "Cross before the autonomous car"
    yielded = w.trial("yield")
    passed = w.trial("pass")
    assert w.step["kind"] == "done"
    # The mirrored crossing is a real one: each choice decides who crossed first.
    assert (yielded["outcome"]["first"], passed["outcome"]["first"]) == ("robot", "human")
    assert passed["points"] > yielded["points"]


def test_a_live_drive_over_the_websocket_runs_in_the_registered_scenario(clocked):
    live, clock = clocked
    make_study(live.db_url, name="cross-live", settings=["crossroads"], trials_per_setting=1,
               in_person=NO_PRACTICE)  # fmt: skip
    token = participant(live.url, "cross-live")
    start, end = drive_at_full_throttle(live, clock, token, CROSSROADS)
    assert start["scenario"]["name"] == "crossroads"
    assert end["state"]["step"] == {"kind": "done", "outcome": "completed"}
    _, ((trial, traj),), _ = rows(live.db_url, token)
    assert trial.setting == "crossroads" and traj.complete
    # Southbound at full throttle: the human car's y fell the whole drive.
    y = np.asarray(traj.states)[:, HUMAN, 1]
    assert y[-1] < y[0] - 20


def test_influence_simulate_runs_the_registered_scenario(tmp_path, capsys):
    code = cli.main(
        ["simulate", "--setting", "crossroads", "--interactions", "2", "--robots",
         "stackelberg,noise", "--humans", "memory", "--processes", "1", "--quiet",
         "--out", str(tmp_path), "--json"]
    )  # fmt: skip
    assert code == 0
    results = json.loads(capsys.readouterr().out)
    assert results["setting"] == "crossroads"
    assert [(p["robot"], p["human"], p["n"]) for p in results["pairs"]] == [
        ("stackelberg", "memory", 2),
        ("noise", "memory", 2),
    ]
    assert results["reverse_time"] == []  # a driver, not a person on foot
