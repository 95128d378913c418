"""The experimenter's pages in Chromium: sign in, create, open, watch bots, exclude, download."""

from __future__ import annotations

import threading

import httpx
import pandas as pd
from playwright.sync_api import expect

from server.bots import run_bots
from server.store.auth import create_experimenter
from server.store.db import make_engine, session_factory, transaction

PASSWORD = "correct horse battery"
BOTS = 4


def test_an_experimenter_runs_a_study_from_the_browser(site, new_page, shots):
    engine = make_engine(site.db_url)
    with transaction(session_factory(engine)) as s:
        create_experimenter(s, "ada", PASSWORD, admin=True)
    engine.dispose()
    page = new_page(width=1280, height=1000, accept_downloads=True)
    page.context.grant_permissions(["clipboard-read", "clipboard-write"])
    page.goto(f"{site.url}/admin")

    # Sign in, after a wrong password.
    page.get_by_label("Username").fill("ada")
    page.get_by_label("Password").fill("wrong password")
    page.get_by_role("button", name="Sign in").click()
    expect(page.locator("#sign-in-error")).to_contain_text("username or password")
    page.get_by_label("Username").fill("ada")
    page.get_by_label("Password").fill(PASSWORD)
    page.get_by_role("button", name="Sign in").click()
    expect(page.get_by_role("link", name="demo", exact=True)).to_be_visible()

    # A pasted configuration with errors: each error is named with its field.
    page.get_by_text("Or paste a whole configuration").click()
    page.locator("#paste-form textarea").fill(
        '{"name": "pasted", "settings": ["motorway"],'
        ' "conditions": [{"name": "a", "planner": "x"}]}'
    )
    page.get_by_role("button", name="Create from configuration").click()
    expect(page.locator("#paste-errors")).to_contain_text("settings: unknown setting(s) motorway")
    expect(page.locator("#paste-errors")).to_contain_text("conditions.0.planner: unknown planner")

    # The form: a bad name is reported next to the name field, then fixed.
    form = page.locator("#create-form")
    form.get_by_label("Name (used in links").fill("web study")
    for setting in ("Intersection", "Roundabout"):
        form.get_by_label(setting).uncheck()
    form.get_by_label("Trials per setting").fill("3")
    page.get_by_role("button", name="Add a condition").click()
    page.get_by_label("Condition 2 name").fill("noise")
    page.get_by_label("Condition 2 robot planner").select_option("noise")
    page.get_by_role("button", name="Create study").click()
    expect(form.locator('[data-error-for="name"]')).to_contain_text("should match pattern")
    page.screenshot(path=str(shots / "1-create-errors.png"), full_page=True)
    form.get_by_label("Name (used in links").fill("web-study")
    page.get_by_role("button", name="Create study").click()
    expect(page.locator("#study-heading")).to_have_text("web-study: Driving with an autonomous car")
    # A new study's exits still use the placeholder codes: the page says so.
    expect(page.get_by_role("alert").filter(has_text="Placeholder codes")).to_contain_text(
        "completed, screened out, declined, full exits still use the code"
    )

    # Pause, then open: the buttons reach the server, which refuses newcomers while paused.
    page.get_by_role("button", name="Pause").click()
    expect(page.locator("#study-state")).to_have_text("paused")
    assert httpx.post(f"{site.url}/api/studies/web-study/start", json={}).status_code == 403
    page.get_by_role("button", name="Open").click()
    expect(page.locator("#study-state")).to_have_text("open")

    link = page.locator("#link-participant")
    expect(link).to_have_value(f"{site.url}/s/web-study")
    page.get_by_role("button", name="Copy the participant link").click()
    expect(page.locator("#copy-status")).to_have_text("Copied the participant link.")
    assert page.evaluate("navigator.clipboard.readText()") == f"{site.url}/s/web-study"

    # Bots take part while the page watches; it refreshes by itself.
    token = httpx.post(
        f"{site.url}/api/admin/token", json={"username": "ada", "password": PASSWORD}
    ).json()["token"]
    tally: dict = {}
    bots = threading.Thread(
        target=lambda: tally.update(run_bots(site.url, "web-study", BOTS, 2, token=token))
    )
    bots.start()
    completed = page.locator('#counts-total [data-status="completed"]')
    expect(completed).to_have_text(str(BOTS), timeout=90_000)
    bots.join()
    assert tally["completed"] == BOTS and tally["errors"] == 0
    expect(page.locator("#people tr")).to_have_count(BOTS)
    chart = page.locator('#charts svg[data-setting="highway"]')
    expect(chart.locator("polyline.curve")).to_have_count(2)  # one line per condition
    expect(chart.locator("polygon.band")).to_have_count(2)
    page.screenshot(path=str(shots / "2-monitoring.png"), full_page=True)

    # Exclude the first participant, with a reason.
    first = page.locator("#people tr").first
    pid = first.get_attribute("data-participant")
    first.get_by_role("button", name=f"Exclude participant {pid}").click()
    page.get_by_label("Reason").fill("failed an attention check")
    page.get_by_role("button", name="Confirm").click()
    expect(page.locator(f'#people tr[data-participant="{pid}"]')).to_contain_text("excluded")

    # Download the long export; it holds every trial, the exclusion marked.
    with page.expect_download() as info:
        page.get_by_role("button", name="Download the long table as CSV").click()
    path = shots / "web-study-long.csv"
    info.value.save_as(path)
    assert info.value.suggested_filename == "web-study-long.csv"
    long = pd.read_csv(path)
    assert len(long) == BOTS * 3
    assert set(long.loc[long["participant"] == int(pid), "excluded"]) == {1}
    assert set(long.loc[long["participant"] != int(pid), "excluded"]) == {0}
    assert set(long["condition"]) == {"stackelberg", "noise"}
    page.screenshot(path=str(shots / "3-after-exclusion.png"), full_page=True)


def test_an_owner_adds_a_viewer_who_sees_the_monitor_but_cannot_pause_the_study(
    site, new_page, shots
):
    from server.store import roles, studies
    from server.study.config import StudyConfig
    from tests.participant_client import Walker

    engine = make_engine(site.db_url)
    with transaction(session_factory(engine)) as s:
        olive = create_experimenter(s, "olive", PASSWORD)
        create_experimenter(s, "vi", PASSWORD)
        study = studies.create_study(s, StudyConfig(name="shared", trials_per_setting=1))
        roles.set_role(s, study, "olive", "owner", roles.audit.SYSTEM)
        assert olive.is_admin is False
    engine.dispose()
    with httpx.Client(base_url=site.url, timeout=60) as http:
        for pid in ("p-one", "p-two", "p-three"):
            w = Walker(http, "shared", PROLIFIC_PID=pid, SESSION_ID=f"s-{pid}")
            w.qualify()
            w.trial()

    def sign_in(page, username):  # type: ignore[no-untyped-def]
        page.goto(f"{site.url}/admin")
        page.get_by_label("Username").fill(username)
        page.get_by_label("Password").fill(PASSWORD)
        page.get_by_role("button", name="Sign in").click()
        expect(page.locator("#who")).to_have_text(username)

    # The owner: no create form (not an admin), one study, and its owner's sections.
    owner = new_page(width=1280, height=1000)
    sign_in(owner, "olive")
    expect(owner.locator("#not-admin")).to_be_visible()
    expect(owner.locator("#create-form")).to_be_hidden()
    owner.get_by_role("link", name="shared", exact=True).click()
    expect(owner.locator("#study-role")).to_have_text("owner")
    expect(owner.locator("#people tr")).to_have_count(3)
    owner.get_by_label("Collaborator's account name").fill("vi")
    owner.get_by_label("Role").select_option("viewer")
    owner.get_by_role("button", name="Add collaborator").click()
    expect(owner.locator('#collaborators tr[data-collaborator="vi"]')).to_contain_text("viewer")
    expect(owner.locator("#audit")).to_contain_text("collaborator-set")
    owner.screenshot(path=str(shots / "1-owner-added-viewer.png"), full_page=True)

    # The viewer: sees the study and its monitor, but nothing that changes it.
    viewer = new_page(width=1280, height=1000)
    sign_in(viewer, "vi")
    expect(viewer.locator("#studies-body tr")).to_have_count(1)
    viewer.get_by_role("link", name="shared", exact=True).click()
    expect(viewer.locator("#study-role")).to_have_text("viewer")
    expect(viewer.locator("#people tr")).to_have_count(3)
    expect(viewer.locator('#counts-total [data-status="in-progress"]')).to_have_text("3")
    expect(viewer.get_by_role("button", name="Pause")).to_be_disabled()
    expect(viewer.locator("#state-note")).to_be_visible()
    expect(viewer.get_by_role("button", name="Exclude participant 1")).to_have_count(0)
    expect(viewer.locator("#collaborators")).to_be_hidden()
    expect(viewer.get_by_role("button", name="Download the long table as CSV")).to_be_visible()
    viewer.screenshot(path=str(shots / "2-viewer-monitor.png"), full_page=True)
    # And the server refuses the pause the page does not offer, with the viewer's own token.
    status = viewer.evaluate(
        """async () => (await fetch('/api/admin/studies/shared/state', {method: 'POST',
            headers: {'content-type': 'application/json', authorization:
              'Bearer ' + sessionStorage.getItem('influence-admin-token')},
            body: JSON.stringify({state: 'paused'})})).status"""
    )
    assert status == 403
    owner.reload()
    expect(owner.locator("#study-state")).to_have_text("open")

    # The owner deletes one participant's data from the monitor page, after confirming.
    owner.get_by_label("Id of the participant to delete").fill("p-two")
    owner.get_by_role("button", name="Delete data…").click()
    expect(owner.locator("#delete-confirm-text")).to_contain_text("cannot be undone")
    owner.get_by_role("button", name="Cancel").click()
    expect(owner.locator("#people tr")).to_have_count(3)
    owner.get_by_role("button", name="Delete data…").click()
    owner.get_by_role("button", name="Delete for good").click()
    expect(owner.locator("#delete-status")).to_contain_text("Deleted participant")
    expect(owner.locator("#people tr")).to_have_count(2)
    expect(owner.locator("#people")).not_to_contain_text("p-two")
    expect(owner.locator("#audit")).to_contain_text("participant-deleted")
    owner.screenshot(path=str(shots / "3-owner-deleted-participant.png"), full_page=True)

    # Signing out revokes the token: the copy the page held no longer works.
    token = viewer.evaluate("sessionStorage.getItem('influence-admin-token')")
    viewer.get_by_role("button", name="Sign out").click()
    expect(viewer.get_by_role("button", name="Sign in")).to_be_visible()
    me = httpx.get(f"{site.url}/api/admin/me", headers={"authorization": f"Bearer {token}"})
    assert me.status_code == 401
    assert not viewer.errors  # type: ignore[attr-defined]
