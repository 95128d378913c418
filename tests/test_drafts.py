"""Drafts over real HTTP and the command line, on both databases: a new study takes no one
until it is opened, opening is refused while an exit still has a placeholder code, a
preview works in a draft, and every change of state is in the audit log."""

from __future__ import annotations

import json
import subprocess
import sys

import httpx
from sqlalchemy import func, select

from server.store.db import make_engine, reader_factory
from server.store.models import Participant
from tests.participant_client import Walker
from tests.studies import OWN_CODES

STUDY = {"name": "pilot", "settings": ["highway"], "trials_per_setting": 1}


def _counted(db_url: str) -> int:
    """Participants who count (previews do not)."""
    engine = make_engine(db_url)
    with reader_factory(engine)() as s:
        n = s.scalar(select(func.count()).select_from(Participant).where(~Participant.preview))
    engine.dispose()
    return n


def test_a_new_study_is_a_draft_that_turns_participants_away_and_its_preview_works(admin, live):
    made = admin.post("/api/admin/studies", json=STUDY)
    assert made.status_code == 201 and made.json()["state"] == "draft"
    # A participant is told it is not open yet, by the API and by the link's page; no code.
    api = admin.post("/api/studies/pilot/start", json={"params": {"PROLIFIC_PID": "early"}})
    assert api.status_code == 403
    assert api.json()["reason"] == "draft" and api.json()["exit"] is None
    assert "has not opened yet" in api.json()["detail"]
    page = httpx.get(f"{live.url}/s/pilot", params={"PROLIFIC_PID": "early"})
    assert page.status_code == 403 and "This study is not open yet" in page.text
    assert "COMPLETE" not in page.text
    assert _counted(live.db_url) == 0
    # The experimenter's preview link runs the whole study in the draft.
    link = admin.get("/api/admin/studies/pilot/links").json()["preview"]
    assert httpx.get(link).status_code == 200  # its page starts the preview
    preview = Walker(admin, "pilot", **dict(httpx.URL(link).params))
    preview.qualify()
    preview.finish()
    assert preview.step == {"kind": "done", "outcome": "completed"}
    assert _counted(live.db_url) == 0
    assert admin.get("/api/admin/studies/pilot").json()["state"] == "draft"
    # There is nothing to pause in a draft, and no study becomes a draft.
    paused = admin.post("/api/admin/studies/pilot/state", json={"state": "paused"})
    assert paused.status_code == 409 and "draft" in paused.json()["detail"]
    assert admin.post("/api/admin/studies/pilot/state", json={"state": "draft"}).status_code == 422
    # The demos are open out of the box (make run): a newcomer takes part at once.
    demo = admin.get("/api/admin/studies/demo").json()
    assert demo["state"] == "open" and demo["placeholder_exits"]
    Walker(admin, "demo", PROLIFIC_PID="newcomer").qualify()


def test_opening_is_refused_while_an_exit_has_a_placeholder_code_and_succeeds_once_set(admin, live):
    assert admin.post("/api/admin/studies", json=STUDY).status_code == 201
    refused = admin.post("/api/admin/studies/pilot/state", json={"state": "open"})
    assert refused.status_code == 409
    assert refused.json()["placeholder_exits"] == ["completed", "screened_out", "declined", "full"]
    assert "cannot open" in refused.json()["detail"]
    assert "completed, screened out, declined, full exits" in refused.json()["detail"]
    # Some codes set: still refused, naming only the exits left.
    some = {**STUDY, "completed": OWN_CODES["completed"], "full": OWN_CODES["full"]}
    assert admin.put("/api/admin/studies/pilot", json=some).status_code == 200
    refused = admin.post("/api/admin/studies/pilot/state", json={"state": "open"})
    assert refused.status_code == 409
    assert refused.json()["placeholder_exits"] == ["screened_out", "declined"]
    assert admin.get("/api/admin/studies/pilot").json()["state"] == "draft"
    # A redirect instead of a code is the study's own too; a requirements check brings in
    # the unsupported exit, which then needs one as well.
    ready = {
        **STUDY, **OWN_CODES,
        "declined": {"code": None, "redirect_url": "https://app.prolific.com/submissions/complete?cc=NO"},
    }  # fmt: skip
    checked = {**ready, "requirements": {}, "unsupported": {"code": "UNSUPPORTED"}}
    assert admin.put("/api/admin/studies/pilot", json=checked).status_code == 200
    refused = admin.post("/api/admin/studies/pilot/state", json={"state": "open"})
    assert refused.status_code == 409 and refused.json()["placeholder_exits"] == ["unsupported"]
    assert admin.put("/api/admin/studies/pilot", json=ready).status_code == 200
    opened = admin.post("/api/admin/studies/pilot/state", json={"state": "open"})
    assert opened.status_code == 200, opened.text
    assert opened.json()["state"] == "open" and opened.json()["placeholder_exits"] == []
    w = Walker(admin, "pilot", PROLIFIC_PID="first")
    w.qualify()
    assert _counted(live.db_url) == 1
    # Open, it takes no configuration that brings a placeholder code back.
    back = admin.put("/api/admin/studies/pilot", json={**ready, "completed": {"code": "COMPLETE"}})
    assert back.status_code == 409 and back.json()["placeholder_exits"] == ["completed"]
    assert (
        admin.get("/api/admin/studies/pilot").json()["config"]["completed"]["code"]
        == (OWN_CODES["completed"]["code"])
    )
    # Each change of state is on record; the refusals changed nothing, so they are not.
    log = admin.get("/api/admin/studies/pilot/audit").json()[::-1]
    assert [(e["action"], e["data"].get("after")) for e in log] == [
        ("study-created", None),
        ("collaborator-set", None),
        ("config-updated", None),
        ("config-updated", None),
        ("config-updated", None),
        ("state", "open"),
    ]
    assert log[-1]["data"] == {"before": "draft", "after": "open"} and log[-1]["actor"] == "ada"


def test_the_command_line_creates_a_draft_and_opens_it_only_once_its_codes_are_set(
    db_url, tmp_path
):
    def cli(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, "-m", "server.cli", "study", *args, "--db", db_url],
                              capture_output=True, text=True)  # fmt: skip

    draft, ready = tmp_path / "draft.json", tmp_path / "ready.json"
    draft.write_text(json.dumps(STUDY))
    ready.write_text(json.dumps({**STUDY, **OWN_CODES}))
    made = cli("create", "--config", str(draft))
    assert made.returncode == 0 and json.loads(made.stdout)["state"] == "draft"
    refused = cli("open", "pilot")
    assert refused.returncode == 2 and refused.stdout == ""
    assert "cannot open" in refused.stderr and "placeholder code" in refused.stderr
    assert json.loads(cli("show", "pilot").stdout)["state"] == "draft"
    paused = cli("pause", "pilot")
    assert paused.returncode == 2 and "is a draft" in paused.stderr
    assert cli("update", "pilot", "--config", str(ready)).returncode == 0
    opened = cli("open", "pilot")
    assert opened.returncode == 0 and json.loads(opened.stdout)["state"] == "open"
    log = json.loads(cli("audit", "pilot").stdout)
    assert log[0]["action"] == "state" and log[0]["data"] == {"before": "draft", "after": "open"}
    assert log[0]["actor"].startswith("cli:")
    assert [e["action"] for e in log] == ["state", "config-updated", "study-created"]
