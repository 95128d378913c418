"""The monitor page in Chromium: pseudonyms for a viewer and raw ids for an editor, every
status in the counts, and a too-fast participant flagged with the reason (the server's clock
moved by the test)."""

from __future__ import annotations

from collections.abc import Iterator

import httpx
import pytest
from playwright.sync_api import expect

from server.clock import ManualClock
from server.store import roles
from server.store.audit import SYSTEM
from server.store.auth import create_experimenter
from server.store.db import make_engine, session_factory, transaction
from server.store.exports import pseudonym
from server.store.models import PARTICIPANT_STATUSES
from server.store.studies import get_study
from server.study.config import StudyConfig
from tests.conftest import LiveServer
from tests.participant_client import Walker, rid
from tests.studies import create_open_study

PASSWORD = "correct horse battery"


@pytest.fixture
def clocked_site(tmp_path) -> Iterator[tuple[LiveServer, ManualClock]]:
    clock = ManualClock()
    with LiveServer(f"sqlite:///{tmp_path / 'web.db'}", clock=clock) as server:
        yield server, clock


def _sign_in(page, url: str, username: str) -> None:  # type: ignore[no-untyped-def]
    page.goto(f"{url}/admin")
    page.get_by_label("Username").fill(username)
    page.get_by_label("Password", exact=True).fill(PASSWORD)
    page.get_by_role("button", name="Sign in").click()
    expect(page.locator("#who")).to_have_text(username)
    page.get_by_role("link", name="watch", exact=True).click()


def test_the_monitor_shows_a_viewer_pseudonyms_an_editor_raw_ids_every_status_and_pace_flags(
    clocked_site, new_page, shots
):
    site, clock = clocked_site
    engine = make_engine(site.db_url)
    with transaction(session_factory(engine)) as s:
        study = create_open_study(s, StudyConfig(
            name="watch", settings=["highway"], trials_per_setting=3, target_per_condition=2,
        ))  # fmt: skip
        for name, role in (("ed", "editor"), ("vi", "viewer")):
            create_experimenter(s, name, PASSWORD)
            roles.set_role(s, study, name, role, SYSTEM)
    with session_factory(engine)() as s:
        key = get_study(s, "watch").pseudonym_key
    engine.dispose()
    with httpx.Client(base_url=site.url, timeout=60) as http:
        script = Walker(http, "watch", PROLIFIC_PID="script")
        person = Walker(http, "watch", PROLIFIC_PID="person")
        late = Walker(http, "watch", PROLIFIC_PID="late")
        script.qualify()
        person.qualify()
        late.qualify()  # both slots are held: this one meets the "full" exit
        assert late.step["outcome"] == "full"
        for _ in range(3):  # a second a trial, for 3 s clips
            k = http.get(f"/api/p/{script.token}/trial").json()["trial"]
            clock.advance(1.0)
            body = {"request_id": rid(), "trial": k, "choice": "pass", "reaction_ms": 700}
            assert script.post("choice", body).status_code == 200
            script.post("next", {"request_id": rid()})

    viewer = new_page(width=1280, height=1000)
    _sign_in(viewer, site.url, "vi")
    expect(viewer.locator("#study-role")).to_have_text("viewer")
    people = viewer.locator("#people")
    expect(people.locator("tr")).to_have_count(3)
    expect(viewer.locator("#people-id-heading")).to_have_text("Pseudonym")
    for pid in ("script", "person", "late"):
        expect(people).to_contain_text(pseudonym(key, f"prolific:{pid}"))
    expect(people).not_to_contain_text("prolific:")
    # Every status has its column, those the page once left out too, counted.
    heads = viewer.locator("#counts thead th")
    expect(heads).to_have_text(["Condition", *PARTICIPANT_STATUSES, "excluded"])
    total = viewer.locator("#counts-total")
    expect(total.locator('[data-status="full"]')).to_have_text("1")
    expect(total.locator('[data-status="unsupported"]')).to_have_text("0")
    expect(total.locator('[data-status="completed"]')).to_have_text("1")
    # The script's three trials, a second each, cannot have waited for their 3 s clips.
    flagged = people.locator("tr", has_text=pseudonym(key, "prolific:script")).locator(".quality")
    expect(flagged).to_have_text(
        "check: 3 of 3 trials answered sooner than their clip lasts (the fastest 1.00 s after "
        "the step before, for a 3.0 s clip)"
    )
    expect(flagged).to_have_class("quality check")
    # A viewer is not offered the bonus table (Prolific's own ids).
    expect(viewer.get_by_role("button", name="Download the long table as CSV")).to_be_visible()
    expect(viewer.get_by_role("button", name="Download the bonus table as CSV")).to_have_count(0)
    viewer.screenshot(path=str(shots / "1-viewer-pseudonyms.png"), full_page=True)

    editor = new_page(width=1280, height=1000)
    _sign_in(editor, site.url, "ed")
    expect(editor.locator("#study-role")).to_have_text("editor")
    expect(editor.locator("#people-id-heading")).to_have_text("Recruitment id")
    for pid in ("script", "person", "late"):
        expect(editor.locator("#people")).to_contain_text(f"prolific:{pid}")
    expect(editor.locator("#people")).not_to_contain_text("pid_")
    editor.screenshot(path=str(shots / "2-editor-raw-ids.png"), full_page=True)
    assert not viewer.errors and not editor.errors  # type: ignore[attr-defined]
