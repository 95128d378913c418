"""Deleting a participant's data on request, on SQLite and PostgreSQL: the rows go, the
exports and analyses no longer hold them, one audit entry stays without the recruitment id,
and while the study runs the next arrival takes the freed condition slot and Latin row."""

from __future__ import annotations

import json
import subprocess
import sys

import httpx
from sqlalchemy import func, select

from analysis.load import trials
from server.store.auth import create_experimenter
from server.store.db import make_engine, session_factory, transaction
from server.store.exports import ROWS, pseudonym
from server.store.models import (
    Event,
    Participant,
    QuestionResponse,
    Study,
    Trajectory,
    Trial,
)
from tests.participant_client import Walker
from tests.studies import open_now

PASSWORD = "correct horse battery"
# With a bonus rate, so the bonus export (Prolific ids by nature) is checked too.
STUDY = {"name": "wd", "trials_per_setting": 1, "conditions": [{"name": "a"}, {"name": "b"}],
         "bonus": {"per_point": 0.01}}  # fmt: skip


def _owner(http: httpx.Client, db_url: str) -> None:
    engine = make_engine(db_url)
    with transaction(session_factory(engine)) as s:
        create_experimenter(s, "olive", PASSWORD, admin=True)
    engine.dispose()
    token = http.post("/api/admin/token", json={"username": "olive", "password": PASSWORD})
    http.headers["authorization"] = f"Bearer {token.json()['token']}"


def _rows(session, model, pid: int) -> int:  # type: ignore[no-untyped-def]
    return session.scalar(
        select(func.count()).select_from(model).where(model.participant_id == pid)
    )


def _every_export(http: httpx.Client) -> str:
    texts = []
    for table in ROWS:
        for fmt in ("csv", "json"):
            for ids in ("pseudonyms", "raw"):
                r = http.get(f"/api/admin/studies/wd/export/{table}?format={fmt}&ids={ids}")
                assert r.status_code == 200
                texts.append(r.text)
    return "\n".join(texts)


def test_deleting_a_participant_removes_their_rows_from_the_database_exports_and_analyses(
    live, http
):
    _owner(http, live.db_url)
    assert http.post("/api/admin/studies", json=STUDY).status_code == 201
    open_now(live.db_url, "wd")
    people = {}
    for name in ("alice", "bob", "carol", "dan"):
        w = Walker(http, "wd", PROLIFIC_PID=name, SESSION_ID=f"s-{name}")
        w.qualify()
        w.finish()
        people[name] = w
    sessions = session_factory(make_engine(live.db_url))
    with transaction(sessions) as s:
        alice = s.scalar(select(Participant).where(Participant.external_id == "prolific:alice"))
        key = s.scalar(select(Study.pseudonym_key).where(Study.name == "wd"))
        first = s.scalar(select(Trial).where(Trial.participant_id == alice.id).limit(1))
        # A trajectory, as in-person and simulated trials store them.
        s.add(Trajectory(trial_id=first.id, dt=0.1, states=[[0.0]], controls=[], late_ticks=0))
    alice_id, alice_arrival = alice.id, alice.arrival
    alice_place = (alice.condition_id, alice.latin_row)
    alias = pseudonym(key, "prolific:alice")
    # Excluded and included again: two more events of hers (and two audit entries).
    for action in ("exclude", "include"):
        r = http.post(f"/api/admin/studies/wd/participants/{alice_id}/{action}",
                      json={"reason": "asked about withdrawing"})  # fmt: skip
        assert r.status_code == 200
    before = _every_export(http)
    assert alias in before and "prolific:alice" in before
    with sessions() as s:
        assert _rows(s, Trial, alice_id) == 3 and _rows(s, QuestionResponse, alice_id) > 0
        assert _rows(s, Event, alice_id) > 2

    # Bad requests first: neither id, both, no confirmation, nobody by that id.
    for body, status in (
        ({"confirm": True}, 422),
        ({"external_id": "alice", "token": people["alice"].token, "confirm": True}, 422),
        ({"external_id": "alice"}, 422),
        ({"external_id": "alice", "confirm": False}, 422),
        ({"external_id": "nobody", "confirm": True}, 404),
    ):
        r = http.post("/api/admin/studies/wd/participants/delete", json=body)
        assert r.status_code == status, (body, r.text)
        assert r.json()["detail"]
    r = http.post("/api/admin/studies/wd/participants/delete",
                  json={"external_id": "alice", "confirm": True})  # fmt: skip
    assert r.status_code == 200, r.text
    removed = r.json()
    assert removed["participant"] == alice_id and removed["trials"] == 3
    assert removed["slot_freed"] is True

    with sessions() as s:
        assert s.get(Participant, alice_id) is None
        for model in (Trial, QuestionResponse, Event):
            assert _rows(s, model, alice_id) == 0, model
        assert s.scalar(select(func.count()).select_from(Trajectory)) == 0
        assert s.scalar(select(func.count()).select_from(Participant)) == 3
    after = _every_export(http)
    assert "alice" not in after and alias not in after
    assert "prolific:bob" in after  # the others are all still there
    for table in ("long", "wide", "questions", "events"):
        rows = http.get(f"/api/admin/studies/wd/export/{table}?format=json").json()
        assert rows and alice_id not in {row.get("participant") for row in rows}, table
    frame = trials(live.db_url, "wd")
    assert len(frame) == 9 and alice_id not in set(frame.participant)

    # One audit entry of the deletion, which does not name her recruitment id.
    log = http.get("/api/admin/studies/wd/audit").json()
    deleted = [e for e in log if e["action"] == "participant-deleted"]
    assert len(deleted) == 1 and deleted[0]["actor"] == "olive"
    assert deleted[0]["data"]["participant"] == alice_id and deleted[0]["data"]["trials"] == 3
    assert "alice" not in json.dumps(log)
    # Every raw-id export above is on record too (each table in both formats, twice).
    # The bonus table is Prolific's ids by nature: on record whichever ids were asked for.
    assert [e["action"] for e in log].count("raw-ids-exported") == 2 * (len(ROWS) * 2 + 2)

    # The study still runs: the next arrival takes her arrival number (her trials' seeds)
    # and, once through the questions, her condition and her Latin row.
    Walker(http, "wd", PROLIFIC_PID="eve", SESSION_ID="s-eve").qualify()
    with sessions() as s:
        eve = s.scalar(select(Participant).where(Participant.external_id == "prolific:eve"))
        assert eve.arrival == alice_arrival and (eve.condition_id, eve.latin_row) == alice_place
        assert s.scalar(select(Study.free_arrivals).where(Study.name == "wd")) == []

    # After it closes, deleting (from the command line, by token) frees nothing.
    http.post("/api/admin/studies/wd/state", json={"state": "closed"})
    # --token=T, one argument: a token may begin with '-', which argparse takes for an option.
    cli = [sys.executable, "-m", "server.cli", "study", "delete-participant", "wd",
           "--db", live.db_url, f"--token={people['bob'].token}"]  # fmt: skip
    unconfirmed = subprocess.run(cli, capture_output=True, text=True)
    assert unconfirmed.returncode == 2 and "--yes" in unconfirmed.stderr
    done = subprocess.run([*cli, "--yes"], capture_output=True, text=True, check=True)
    assert json.loads(done.stdout)["slot_freed"] is False
    with sessions() as s:
        assert s.scalar(select(func.count()).select_from(Participant)
                        .where(Participant.external_id == "prolific:bob")) == 0  # fmt: skip
        assert s.scalar(select(Study.free_arrivals).where(Study.name == "wd")) == []
    log = http.get("/api/admin/studies/wd/audit").json()
    assert log[0]["action"] == "participant-deleted" and log[0]["actor"].startswith("cli:")
    assert "bob" not in json.dumps(log)
    sessions.kw["bind"].dispose()
