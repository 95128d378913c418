"""The experimenter's pages in Chromium: sign in, create a draft, set its codes and launch it,
watch bots, exclude, download; accounts: resets, disabling, one's own password."""

from __future__ import annotations

import re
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
    page.get_by_label("Password", exact=True).fill("wrong password")
    page.get_by_role("button", name="Sign in").click()
    expect(page.locator("#sign-in-error")).to_contain_text("username or password")
    page.get_by_label("Username").fill("ada")
    page.get_by_label("Password", exact=True).fill(PASSWORD)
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

    # It is a draft: participants are told it is not open yet, its preview runs, there is
    # nothing to pause, and the launch is refused, with the reason, until the codes are set.
    expect(page.locator("#study-state")).to_have_text("draft")
    expect(page.locator("#draft-note")).to_be_visible()
    expect(page.get_by_role("button", name="Pause")).to_be_disabled()
    visitor = new_page()
    visitor.goto(f"{site.url}/s/web-study?PROLIFIC_PID=early")
    expect(visitor.get_by_role("heading", name="This study is not open yet")).to_be_visible()
    visitor.goto(page.locator("#link-preview").input_value())
    expect(visitor).to_have_url(re.compile(r"/p/[\w-]+$"))
    expect(visitor.get_by_role("heading", name="Consent")).to_be_visible()
    page.get_by_role("button", name="Open").click()
    expect(page.locator("#state-error")).to_contain_text("cannot open")
    expect(page.locator("#state-error")).to_contain_text("placeholder code")
    expect(page.locator("#study-state")).to_have_text("draft")
    page.screenshot(path=str(shots / "1b-draft-refused.png"), full_page=True)
    for exit in ("Completed", "Screened out", "Declined"):
        page.get_by_label(f"{exit}: code").fill(f"C0DE-{exit[:4].upper()}")
    page.get_by_label("Full or closed: redirect URL").fill("https://app.prolific.com/x?cc=FULL1")
    page.get_by_label("Full or closed: code").fill("")
    page.get_by_role("button", name="Save exit codes").click()
    expect(page.locator("#exits-status")).to_contain_text("Saved")
    expect(page.locator("#placeholder-warning")).to_be_hidden()
    page.get_by_role("button", name="Open").click()
    expect(page.locator("#study-state")).to_have_text("open")
    expect(page.locator("#draft-note")).to_be_hidden()
    expect(page.locator("#audit")).to_contain_text("state")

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
    from server.store import roles
    from server.study.config import StudyConfig
    from tests.participant_client import Walker
    from tests.studies import create_open_study

    engine = make_engine(site.db_url)
    with transaction(session_factory(engine)) as s:
        olive = create_experimenter(s, "olive", PASSWORD)
        create_experimenter(s, "vi", PASSWORD)
        study = create_open_study(s, StudyConfig(name="shared", trials_per_setting=1))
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
        page.get_by_label("Password", exact=True).fill(PASSWORD)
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


def test_an_admin_resets_and_disables_accounts_and_a_reset_account_must_choose_a_password(
    site, new_page, shots
):
    engine = make_engine(site.db_url)
    with transaction(session_factory(engine)) as s:
        create_experimenter(s, "ada", PASSWORD, admin=True)
        create_experimenter(s, "olive", PASSWORD)
    engine.dispose()
    new = "olive's own passphrase"

    def sign_in(page, username, password):  # type: ignore[no-untyped-def]
        page.get_by_label("Username").fill(username)
        page.get_by_label("Password", exact=True).fill(password)
        page.get_by_role("button", name="Sign in").click()

    admin = new_page(width=1280, height=1000)
    admin.goto(f"{site.url}/admin")
    sign_in(admin, "ada", PASSWORD)
    admin.get_by_role("link", name="Accounts").click()
    expect(admin.locator('#accounts-body tr[data-account="olive"]')).to_contain_text("active")
    # One's own row offers nothing: the server refuses resetting or disabling oneself.
    expect(admin.locator('#accounts-body tr[data-account="ada"] button')).to_have_count(0)
    admin.get_by_role("button", name="Reset the password of olive").click()
    expect(admin.locator("#account-confirm-text")).to_contain_text("signed out")
    admin.get_by_role("button", name="Reset", exact=True).click()
    expect(admin.locator("#reset-result")).to_be_visible()
    temporary = admin.locator("#reset-password").inner_text()
    assert len(temporary) >= 16
    expect(admin.locator('#accounts-body tr[data-account="olive"]')).to_contain_text(
        "must change password"
    )
    admin.screenshot(path=str(shots / "1-reset.png"), full_page=True)

    # Olive signs in with it: the page asks only for her own password, wherever she goes.
    olive = new_page(width=390, height=800)  # a phone's width
    olive.goto(f"{site.url}/admin")
    sign_in(olive, "olive", temporary)
    expect(olive.locator("#must-change")).to_be_visible()
    olive.goto(f"{site.url}/admin#/")
    expect(olive.locator("#must-change")).to_be_visible()
    expect(olive.locator("#studies")).to_be_hidden()
    olive.screenshot(path=str(shots / "2-must-change.png"), full_page=True)
    olive.get_by_label("Current password").fill(temporary)
    olive.get_by_label("New password (10").fill(new)
    olive.get_by_label("New password again").fill(new + "!")
    olive.get_by_role("button", name="Change password").click()
    expect(olive.locator("#password-error")).to_have_text("The two new passwords are not the same.")
    olive.get_by_label("New password again").fill(new)
    olive.get_by_role("button", name="Change password").click()
    expect(olive.get_by_role("heading", name="Studies")).to_be_visible()
    expect(olive.locator("#who")).to_have_text("olive")

    # Disabled, her open page stops working at once and she cannot sign in again.
    admin.get_by_role("link", name="Accounts").click()
    admin.get_by_role("button", name="Disable olive").click()
    admin.get_by_role("button", name="Disable", exact=True).click()
    expect(admin.locator('#accounts-body tr[data-account="olive"]')).to_contain_text("disabled")
    olive.reload()
    expect(olive.get_by_role("button", name="Sign in")).to_be_visible()
    sign_in(olive, "olive", new)
    expect(olive.locator("#sign-in-error")).to_contain_text("disabled")
    admin.get_by_role("button", name="Enable olive").click()
    expect(admin.locator('#accounts-body tr[data-account="olive"]')).to_contain_text("active")
    sign_in(olive, "olive", new)
    expect(olive.locator("#who")).to_have_text("olive")
    for action in ("password-reset", "password-changed", "account-disabled", "account-enabled"):
        expect(admin.locator("#accounts-audit")).to_contain_text(action)
    admin.screenshot(path=str(shots / "3-accounts-audit.png"), full_page=True)

    # Her own password, from the page: the current one is checked.
    admin.get_by_role("link", name="Your password").click()
    admin.get_by_label("Current password").fill("not the password")
    admin.get_by_label("New password (10").fill("ada's next passphrase")
    admin.get_by_label("New password again").fill("ada's next passphrase")
    admin.get_by_role("button", name="Change password").click()
    expect(admin.locator("#password-error")).to_contain_text("current password is not right")
    admin.get_by_label("Current password").fill(PASSWORD)
    admin.get_by_role("button", name="Change password").click()
    expect(admin.locator("#password-status")).to_contain_text("Password changed")
    signed = httpx.post(f"{site.url}/api/admin/token",
                        json={"username": "ada", "password": "ada's next passphrase"})  # fmt: skip
    assert signed.status_code == 200
    assert not admin.errors and not olive.errors  # type: ignore[attr-defined]
