"""``influence replay`` replays every kind of trial: a live drive and a simulation run
come out of it with no difference, and a changed robot control or record is caught."""

from __future__ import annotations

import json

from sqlalchemy import select, update

from server import cli
from server.store.db import make_engine, session_factory, transaction
from server.store.models import Trajectory, Trial
from tests.realtime_helpers import drive_at_full_throttle, make_study, participant
from tests.test_realtime import HIGHWAY, NO_PRACTICE


def _replay(url: str, study: str, capsys) -> tuple[int, dict]:  # type: ignore[no-untyped-def]
    code = cli.main(["replay", "--db", url, "--study", study, "--json", "--processes", "1"])
    return code, json.loads(capsys.readouterr().out)


def test_a_live_drive_replays_with_no_difference_and_a_changed_robot_control_is_caught(
    clocked,
    capsys,
):
    live, clock = clocked
    make_study(live.db_url, name="drives", settings=["highway"], trials_per_setting=1,
               in_person=NO_PRACTICE)  # fmt: skip
    token = participant(live.url, "drives")
    _, end = drive_at_full_throttle(live, clock, token, HIGHWAY)
    assert end["state"]["step"] == {"kind": "done", "outcome": "completed"}
    capsys.readouterr()
    code, clean = _replay(live.db_url, "drives", capsys)
    assert code == 0 and clean["by_kind"] == {"online": 0, "live": 1, "simulated": 0}
    assert clean["differences"] == []
    engine = make_engine(live.db_url)
    with transaction(session_factory(engine)) as s:
        traj = s.scalar(select(Trajectory))
        controls = [list(map(list, step)) for step in traj.controls]
        controls[40][0][1] += 0.5  # the robot's acceleration at step 40
        s.execute(update(Trajectory).where(Trajectory.id == traj.id).values(controls=controls))
    engine.dispose()
    code, dirty = _replay(live.db_url, "drives", capsys)
    assert code == 1 and dirty["differences"][0]["fields"] == ["robot_controls"]


def test_a_stored_simulation_run_replays_with_no_difference_and_a_changed_record_is_caught(
    db_url, tmp_path, capsys
):
    code = cli.main(
        ["simulate", "--db", db_url, "--study", "simrun", "--interactions", "2", "--robots",
         "stackelberg,noise", "--humans", "memory,bc-last4", "--processes", "1", "--quiet",
         "--out", str(tmp_path)]
    )  # fmt: skip
    assert code == 0
    capsys.readouterr()
    code, clean = _replay(db_url, "simrun", capsys)
    assert code == 0 and clean["by_kind"] == {"online": 0, "live": 0, "simulated": 8}
    assert clean["differences"] == []
    engine = make_engine(db_url)
    with transaction(session_factory(engine)) as s:
        t = s.scalars(select(Trial).order_by(Trial.id)).all()[5]
        outcome = {**t.outcome, "lane_progress_m": t.outcome["lane_progress_m"] + 1.0}
        s.execute(update(Trial).where(Trial.id == t.id).values(outcome=outcome))
    engine.dispose()
    code, dirty = _replay(db_url, "simrun", capsys)
    assert code == 1 and dirty["differences"] == [
        {"participant": t.participant_id, "trial": t.index, "kind": "simulated",
         "fields": ["outcome"]}
    ]  # fmt: skip
