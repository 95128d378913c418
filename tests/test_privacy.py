"""Privacy over real HTTP and the real command line, on SQLite and PostgreSQL: pseudonyms on a
viewer's monitor, one export rule for the API and the CLI (raw ids and the bonus an owner's,
audited), and the debrief only for those who reach it."""

from __future__ import annotations

import json
import subprocess
import sys

import httpx
import pytest
from sqlalchemy import select

from server.api.state import _content
from server.store import roles
from server.store.audit import SYSTEM
from server.store.auth import create_experimenter
from server.store.db import make_engine, session_factory, transaction
from server.store.exports import ROWS, pseudonym
from server.store.models import AuditEntry, Participant
from server.store.studies import get_study
from server.study.config import StudyConfig
from tests.participant_client import Walker, rid
from tests.studies import create_open_study

PASSWORD = "correct horse battery"
ROLES = {"olive": "owner", "ed": "editor", "vi": "viewer"}  # none of them an admin


def _sessions(url: str):  # type: ignore[no-untyped-def]
    return session_factory(make_engine(url))


def _study_with_team(url: str, **config) -> None:  # type: ignore[no-untyped-def]
    """Study ``config`` with an owner, an editor and a viewer (olive, ed, vi)."""
    with transaction(_sessions(url)) as s:
        study = create_open_study(s, StudyConfig(**config))
        for name, role in ROLES.items():
            create_experimenter(s, name, PASSWORD)
            roles.set_role(s, study, name, role, SYSTEM)


def _as(http: httpx.Client, name: str) -> dict[str, str]:
    r = http.post("/api/admin/token", json={"username": name, "password": PASSWORD})
    return {"authorization": f"Bearer {r.json()['token']}"}


def _key(url: str, study: str) -> str:
    with _sessions(url)() as s:
        return get_study(s, study).pseudonym_key


def _audit(url: str) -> list[tuple[str, str, dict]]:
    with _sessions(url)() as s:
        rows = s.scalars(select(AuditEntry).order_by(AuditEntry.id))
        return [(e.actor, e.action, e.data) for e in rows if e.action == "raw-ids-exported"]


def test_a_viewer_sees_pseudonyms_on_the_monitor_and_an_editor_or_owner_the_raw_ids(live, http):
    _study_with_team(live.db_url, name="priv", settings=["highway"], trials_per_setting=1)
    for pid in ("alice", "bob"):
        Walker(http, "priv", PROLIFIC_PID=pid, SESSION_ID=f"s-{pid}").qualify()
    key = _key(live.db_url, "priv")
    viewer = _as(http, "vi")
    r = http.get("/api/admin/studies/priv/monitor", headers=viewer)
    assert r.status_code == 200
    m = r.json()
    assert m["ids"] == "pseudonyms"
    assert "prolific:" not in r.text and "alice" not in r.text and "bob" not in r.text
    shown = {p["id"]: p["external_id"] for p in m["people"]}
    expected = {pseudonym(key, "prolific:alice"), pseudonym(key, "prolific:bob")}
    assert set(shown.values()) == expected
    # The viewer's own exports name each participant number with the same pseudonym: the
    # monitor joins nothing the exports do not already say.
    wide = http.get("/api/admin/studies/priv/export/wide?format=json", headers=viewer).json()
    assert {w["participant"]: w["external_id"] for w in wide} == shown
    for name in ("ed", "olive"):
        m = http.get("/api/admin/studies/priv/monitor", headers=_as(http, name)).json()
        assert m["ids"] == "raw", name
        assert {p["external_id"] for p in m["people"]} == {"prolific:alice", "prolific:bob"}
    assert _audit(live.db_url) == []  # looking at the monitor is no export


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "server.cli", *args], capture_output=True, text=True
    )


SURVEY = [{"id": "age", "kind": "number", "text": "Your age?", "min": 18, "max": 99}]


def test_the_command_line_exports_by_the_apis_rule_raw_ids_and_the_bonus_audited(
    live, http, tmp_path
):
    _study_with_team(
        live.db_url, name="pay", settings=["highway"], trials_per_setting=1, survey=SURVEY,
        bonus={"per_point": 0.01},
    )  # fmt: skip
    done = Walker(http, "pay", PROLIFIC_PID="5f0c0ffee", SESSION_ID="s-1")
    done.qualify()
    done.finish()
    r = done.post("survey", {"request_id": rid(), "answers": {"age": 33}})
    assert r.json()["status"] == "completed"
    with _sessions(live.db_url)() as s:
        score = s.scalar(select(Participant.score))
    assert score > 0, "the bonus table needs a completer with a bonus"
    # The API: the bonus table (Prolific's own ids) is an owner's, and audited.
    for name in ("vi", "ed"):
        refused = http.get("/api/admin/studies/pay/export/bonus", headers=_as(http, name))
        assert refused.status_code == 403 and "owner" in refused.json()["detail"], name
    bonus = http.get("/api/admin/studies/pay/export/bonus", headers=_as(http, "olive"))
    assert bonus.status_code == 200 and bonus.text.startswith("5f0c0ffee,")
    assert _audit(live.db_url) == [("olive", "raw-ids-exported", {"table": "bonus"})]

    db = ["--db", live.db_url, "--study", "pay"]
    # Everything, not asking for raw ids: the pseudonymous tables, and the bonus left out.
    out = tmp_path / "all"
    everything = _cli("export", *db, "--table", "all", "--out", str(out))
    assert everything.returncode == 0, everything.stderr
    assert "left out bonus" in everything.stdout
    written = sorted(p.name for p in out.iterdir())
    assert written == sorted(f"pay-{t}.csv" for t in list(ROWS) if t != "bonus")
    for path in out.iterdir():
        assert "5f0c0ffee" not in path.read_text(), path.name
    assert len(_audit(live.db_url)) == 1  # nothing raw left: nothing audited
    # The survey and the bonus tables, one by one (argparse refused both before).
    survey = _cli("export", *db, "--table", "survey", "--out", str(tmp_path / "survey.csv"))
    assert survey.returncode == 0, survey.stderr
    lines = (tmp_path / "survey.csv").read_text().splitlines()
    assert lines[0].startswith("participant,item,kind,answer") and ",age,number,33," in lines[1]
    paid = _cli("export", *db, "--table", "bonus", "--out", str(tmp_path / "bonus.csv"))
    assert paid.returncode == 0, paid.stderr
    assert (tmp_path / "bonus.csv").read_text() == bonus.text
    # Everything with raw ids: every table, each one's export in the audit log.
    raw = tmp_path / "raw"
    assert _cli("export", *db, "--table", "all", "--raw-ids", "--out", str(raw)).returncode == 0
    assert sorted(p.name for p in raw.iterdir()) == sorted(f"pay-{t}.csv" for t in list(ROWS))
    assert "prolific:5f0c0ffee" in (raw / "pay-long.csv").read_text()
    entries = _audit(live.db_url)
    cli_user = entries[1][0]
    assert cli_user.startswith("cli:")
    assert entries[1:] == [
        (cli_user, "raw-ids-exported", {"table": t}) for t in ["bonus", *list(ROWS)]
    ]
    # Refusals, with the API's words, and nothing audited for them.
    nothing = _cli("export", "--db", live.db_url, "--study", "demo", "--table", "bonus",
                   "--out", str(tmp_path / "none.csv"))  # fmt: skip
    assert nothing.returncode == 2 and "'demo' has no bonus rate" in nothing.stderr
    unknown = _cli("export", *db, "--table", "secrets", "--out", str(tmp_path / "x"))
    assert unknown.returncode == 2 and "invalid choice: 'secrets'" in unknown.stderr
    assert len(_audit(live.db_url)) == len(entries)


DEBRIEF = "The robot car was testing how it could influence you."


def _has_debrief(state: dict) -> bool:
    return "debrief" in state["content"] or DEBRIEF in json.dumps(state)


def test_only_those_who_complete_are_sent_the_debrief(live, http):
    with transaction(_sessions(live.db_url)) as s:
        create_open_study(s, StudyConfig(
            name="ends", settings=["highway"], trials_per_setting=1, debrief=DEBRIEF,
            target_per_condition=1,
        ))  # fmt: skip
    declined = Walker(http, "ends", PROLIFIC_PID="no")
    r = declined.post("consent", {"request_id": rid(), "agree": False})
    assert r.json()["step"]["outcome"] == "withdrawn"
    screened = Walker(http, "ends", PROLIFIC_PID="wrong")
    screened.consent()
    screened.instructions()
    while screened.step["kind"] == "question":
        screened.answer(correct=False)
    assert screened.step["outcome"] == "screened-out"
    first, late = Walker(http, "ends", PROLIFIC_PID="first"), Walker(http, "ends")
    first.qualify()  # holds the one slot
    late.qualify()
    assert late.step["outcome"] == "full"
    for w, answer in ((declined, r.json()), (screened, screened.state), (late, late.state)):
        assert not _has_debrief(answer), answer["step"]
        assert not _has_debrief(w.refresh()), w.step  # nor when the page reloads
    first.finish()
    assert first.step["outcome"] == "completed"
    assert first.state["content"]["debrief"] == DEBRIEF
    assert first.refresh()["content"]["debrief"] == DEBRIEF


@pytest.mark.parametrize("outcome", ["withdrawn", "screened-out", "full", "unsupported"])
def test_no_ending_but_completing_carries_the_debrief(outcome):
    config = StudyConfig(name="x", debrief=DEBRIEF)
    shown = _content(None, config, Participant(step={"kind": "done", "outcome": outcome}))
    assert "debrief" not in shown and "code" in shown
    done = _content(None, config, Participant(step={"kind": "done", "outcome": "completed"}))
    assert done["debrief"] == DEBRIEF
