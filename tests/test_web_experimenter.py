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
        create_experimenter(s, "ada", PASSWORD)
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
