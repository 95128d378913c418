"""In-person mode over a real WebSocket: driving in Chromium, disconnects, a tracked crossing.

The server's clock is a ManualClock here: a test moves it one control
period at a time, each tick stepped before the next, so what a key press
or a tracker's position did is known to the step.
"""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Iterator

import httpx
import numpy as np
import pytest
from playwright.sync_api import expect
from websockets.exceptions import ConnectionClosedOK, InvalidStatus

from server.clock import ManualClock
from server.humans import training
from server.realtime import tracker_client
from server.sim import scenarios
from server.sim.agents import HUMAN, ROBOT
from server.sim.outcome import REVERSE_SPEED
from server.store.db import make_engine, reader_factory
from server.store.trajectories import complete_drives
from server.study.config import ConditionConfig, InPersonConfig
from server.study.steps import DriveStep
from tests.conftest import LiveServer
from tests.realtime_helpers import (
    experimenter_token,
    make_study,
    participant,
    rows,
    running,
    steps,
    stored_drives,
    until,
    until_command,
    until_tracked,
    ws,
)

HIGHWAY = scenarios.get("highway")
DRONE = scenarios.get("drone")
NO_PRACTICE = InPersonConfig(practice_points=None)


@pytest.fixture
def clocked_site(tmp_path) -> Iterator[tuple[LiveServer, ManualClock]]:
    """The same on one SQLite file, for the browser tests."""
    clock = ManualClock()
    with LiveServer(f"sqlite:///{tmp_path / 'web.db'}", clock=clock) as server:
        yield server, clock


def test_a_driver_in_chromium_drives_a_live_trial_with_the_keyboard(clocked_site, new_page, shots):
    site, clock = clocked_site
    make_study(site.db_url, name="live", settings=["highway"], trials_per_setting=1,
               in_person=NO_PRACTICE)  # fmt: skip
    page = new_page(width=1100, height=850)
    page.goto(f"{site.url}/s/live")
    page.get_by_role("button", name="I agree to take part").click()
    page.get_by_role("button", name="I have read the instructions").click()
    expect(page.locator("#drive-heading")).to_have_text("Drive 1 of 1")
    token = page.url.rstrip("/").split("/")[-1]
    page.get_by_role("button", name="Start driving").click()
    expect(page.locator("#drive-status")).to_have_text("Drive!")
    drive = running(site, token)
    clock.settle()  # step 0 is taken at the start
    human = HIGHWAY.human
    page.keyboard.down("ArrowUp")
    until_command(drive, 0.0, human.max_accel)
    steps(clock, HIGHWAY.dt, 30)  # 3 s of throttle
    page.screenshot(path=str(shots / "driving.png"))
    page.keyboard.up("ArrowUp")
    page.keyboard.down("ArrowDown")
    until_command(drive, 0.0, human.min_accel)
    steps(clock, HIGHWAY.dt, 10)  # then 1 s of braking
    page.keyboard.up("ArrowDown")
    until_command(drive, 0.0, 0.0)
    steps(clock, HIGHWAY.dt, HIGHWAY.steps - 41, last=True)
    expect(page.locator("#done")).to_be_visible(timeout=20_000)
    expect(page.locator("#done-heading")).to_have_text("Thank you")
    page.screenshot(path=str(shots / "done.png"))
    assert page.errors == []

    p, found, _ = rows(site.db_url, token)
    assert p.status == "completed" and len(found) == 1
    trial, traj = found[0]
    controls = np.asarray(traj.controls)[:, HUMAN]  # the human's (steer, accel) per step
    speed = np.asarray(traj.states)[:, HUMAN, 3]
    # Each key press reached the car for exactly the periods it was held.
    assert np.flatnonzero(controls[:, 1] == human.max_accel).tolist() == list(range(1, 31))
    assert np.flatnonzero(controls[:, 1] == human.min_accel).tolist() == list(range(31, 41))
    assert np.flatnonzero(controls[:, 1]).tolist() == list(range(1, 41))
    assert (controls[:, 0] == 0).all()
    assert speed[31] > min(speed[1] + 2, human.max_speed - 0.01)  # it sped up ...
    assert speed[41] < speed[31] - 1  # ... and slowed down
    # The server's own tick times are the clock's: on time, one period apart.
    assert traj.tick_ms == pytest.approx([100.0 * k for k in range(HIGHWAY.steps)])
    assert traj.late_ticks == 0 and traj.complete and trial.outcome["complete"] is True


def test_a_disconnect_mid_drive_stores_it_incomplete_and_loses_nothing_else(clocked):
    live, clock = clocked
    make_study(live.db_url, name="cut", settings=["highway"], trials_per_setting=2,
               in_person=NO_PRACTICE)  # fmt: skip
    token = participant(live.url, "cut")
    with ws(live.url, token) as page:
        page.send(json.dumps({"type": "begin"}))
        until("start", page)
        drive = running(live, token)
        clock.settle()
        page.send(json.dumps({"type": "control", "throttle": 1}))
        until_command(drive, 0.0, HIGHWAY.human.max_accel)
        steps(clock, HIGHWAY.dt, 20)
        assert [until("tick", page)["step"] for _ in range(21)] == list(range(1, 22))
    # The page is gone after step 20; the server stores what happened at once and moves on.
    ((trial, traj),) = stored_drives(live.db_url, token, 1)
    p, _, events = rows(live.db_url, token)
    assert p.step == DriveStep(index=1)
    assert not traj.complete and trial.outcome["complete"] is False and trial.points == 0
    assert len(traj.tick_ms) == 21 and len(traj.states) == 22
    assert "drive-incomplete" in events
    with ws(live.url, token) as page:  # reconnecting, the session goes on with the next drive
        page.send(json.dumps({"type": "begin"}))
        start = until("start", page)
        assert start["index"] == 1
        running(live, token)
        clock.settle()
        steps(clock, HIGHWAY.dt, HIGHWAY.steps - 1, last=True)
        end = until("end", page)
        assert end["state"]["step"] == {"kind": "done", "outcome": "completed"}
    p, found, _ = rows(live.db_url, token)
    assert [(t.index, j.complete) for t, j in found] == [(0, False), (1, True)]
    assert p.status == "completed"
    # Cloning learns from the live drives, the incomplete one left out.
    engine = make_engine(live.db_url)
    with reader_factory(engine)() as s:
        drives = complete_drives(s, "cut", "highway")
    engine.dispose()
    assert [d["interaction"] for d in drives] == [2]
    policy = training.from_drives(drives, "first:4", "highway", "study cut")
    assert policy.meta["samples"] == HIGHWAY.steps and policy.meta["synthetic"] is False


def _drone_study(url: str, name: str, tracker: bool) -> None:
    make_study(
        url,
        name=name,
        settings=["drone"],
        trials_per_setting=1,
        conditions=[
            ConditionConfig(name="stackelberg"),
            ConditionConfig(name="belief-entropy", planner="belief-entropy"),
        ],
        within=["stackelberg", "belief-entropy"],
        in_person=InPersonConfig(practice_points=None, tracker=tracker),
    )


def _secret(live: LiveServer, admin: str, study: str, pid: int) -> httpx.Response:
    return httpx.get(
        f"{live.url}/api/admin/studies/{study}/participants/{pid}/tracker",
        headers={"authorization": f"Bearer {admin}"},
    )


def test_the_drone_crossing_runs_from_the_trackers_stream_under_the_drives_secret(clocked):
    live, clock = clocked
    _drone_study(live.db_url, "drone", tracker=True)
    admin = experimenter_token(live)
    token = participant(live.url, "drone")
    pid = rows(live.db_url, token)[0].id
    walked = []
    for _ in range(2):
        with ws(live.url, token) as page:
            page.send(json.dumps({"type": "begin"}))
            start = until("start", page)
            assert start["tracker"] is True and "secret" not in json.dumps(start)
            drive = running(live, token)
            clock.settle()
            r = _secret(live, admin, "drone", pid)
            assert r.status_code == 200, r.text
            assert r.json()["drive"] == start["index"] and r.json()["secret"] not in token
            x0, y = start["state"][HUMAN][:2]
            path = []
            with ws(live.url, r.json()["path"].removeprefix("/ws/p/")) as tracker:
                # Step 0 was taken at the start; a sample for each of the others.
                for k in range(1, DRONE.steps):
                    # The lab's tracker: a person walking +x at 1.2 m/s, one sample a period.
                    x = round(min(x0 + 0.12 * k, 9.9), 4)
                    tracker.send(json.dumps({"type": "position", "x": x, "y": y}))
                    until_tracked(drive, x, y)  # the server has it before the period ends
                    path.append(x)
                    steps(clock, DRONE.dt, 1, last=k == DRONE.steps - 1)
                end = until("end", page)
                with pytest.raises(ConnectionClosedOK):  # the drive is over, and its feed
                    tracker.recv(timeout=30)
            assert end["type"] == "end"
            walked.append(path)
    p, found, _ = rows(live.db_url, token)
    assert p.status == "completed" and [t.condition for t, _ in found] == sorted(
        ["stackelberg", "belief-entropy"], key=[r["condition"] for r in p.schedule].index
    )
    for (trial, traj), path in zip(found, walked, strict=True):
        states = np.asarray(traj.states)
        # The stored path is the tracked one, sample by sample.
        assert states[2:, HUMAN, 0].tolist() == path and np.ptp(states[2:, HUMAN, 1]) == 0
        # Before the first sample the person stood where the page was told (to 4 decimals).
        np.testing.assert_allclose(states[:2, HUMAN, 1], states[2, HUMAN, 1], atol=5e-5)
        # Reverse time, by hand: periods in which the drone flew backwards (-y) along its path.
        backwards = int((states[1:, ROBOT, 3] < -REVERSE_SPEED).sum())
        assert trial.outcome["robot_reversed_s"] == pytest.approx(backwards * DRONE.dt)
        assert traj.complete


def test_the_tracker_socket_refuses_unknown_links_and_wrong_secrets_before_accepting(clocked):
    live, _ = clocked
    _drone_study(live.db_url, "tracked", tracker=True)
    _drone_study(live.db_url, "untracked", tracker=False)
    admin = experimenter_token(live)
    tracked, untracked = participant(live.url, "tracked"), participant(live.url, "untracked")
    with ws(live.url, tracked) as a, ws(live.url, untracked) as b:
        for page in (a, b):
            page.send(json.dumps({"type": "begin"}))
            until("start", page)
        secret = _secret(live, admin, "tracked", rows(live.db_url, tracked)[0].id).json()["secret"]
        refused = [
            ("made-up-token", f"?secret={secret}"),
            (tracked, ""),  # the participant's link alone
            (tracked, f"?secret={tracked}"),
            (tracked, "?secret=" + "x" * len(secret)),
            (untracked, f"?secret={secret}"),
        ]
        for token, query in refused:
            with pytest.raises(InvalidStatus) as no:
                ws(live.url, token, f"/input{query}")
            assert no.value.response.status_code == 403
        # A study without a tracker has no secret to show.
        r = _secret(live, admin, "untracked", rows(live.db_url, untracked)[0].id)
        assert r.status_code == 409 and "does not use a motion tracker" in r.json()["detail"]
        with ws(live.url, tracked, f"/input?secret={secret}") as tracker:
            tracker.send(json.dumps({"type": "control", "x": 1}))
            assert "the tracker sends" in until("error", tracker)["detail"]


def test_the_participants_own_page_cannot_send_positions(clocked):
    live, clock = clocked
    _drone_study(live.db_url, "walk", tracker=True)
    token = participant(live.url, "walk")
    with ws(live.url, token) as page:
        page.send(json.dumps({"type": "begin"}))
        start = until("start", page)
        running(live, token)
        clock.settle()
        # Teleporting across the room would make the crossing's points.
        page.send(json.dumps({"type": "position", "x": 9.5, "y": start["state"][HUMAN][1]}))
        assert "motion tracker" in until("error", page)["detail"]
        steps(clock, DRONE.dt, DRONE.steps - 1, last=True)
        until("end", page)
    ((_, traj),) = stored_drives(live.db_url, token, 1)
    person = np.asarray(traj.states)[:, HUMAN]
    # The person walked (slowing down: nobody pressed a key); nothing carried them across.
    assert np.abs(np.diff(person[:, 0])).max() <= DRONE.human.max_speed * DRONE.dt + 1e-4
    assert person[:, 0].max() < person[0, 0] + 2


@pytest.mark.parametrize("db_url", ["sqlite"], indirect=True)
def test_bad_messages_get_an_error_and_the_drive_goes_on(clocked):
    live, clock = clocked
    make_study(live.db_url, name="bad", settings=["highway"], trials_per_setting=1,
               in_person=NO_PRACTICE)  # fmt: skip
    token = participant(live.url, "bad")
    with ws(live.url, "not-a-token") as page:
        page.send(json.dumps({"type": "begin"}))
        err = until("error", page)
        assert err["status"] == 404 and "unknown participant link" in err["detail"]
    with ws(live.url, token) as page:
        page.send(json.dumps({"type": "hello"}))
        assert "begin" in until("error", page)["detail"]
        page.send("{not json")
        assert "not JSON" in until("error", page)["detail"]
        page.send(json.dumps({"type": "begin"}))
        until("start", page)
        running(live, token)
        clock.settle()
        for bad, words in [
            (json.dumps({"type": "control", "steer": "left"}), "steer must be a number"),
            ("{not json", "not JSON"),
            (b"\xff\xfe", "JSON text"),
            (json.dumps([1, 2]), "JSON objects"),
            (json.dumps({"type": "position", "x": 1, "y": 1}), "motion tracker"),
        ]:
            page.send(bad)
            assert words in until("error", page)["detail"]
        steps(clock, HIGHWAY.dt, HIGHWAY.steps - 1, last=True)
        end = until("end", page)
        assert end["state"]["status"] == "completed"
    ((_, traj),) = stored_drives(live.db_url, token, 1)
    assert traj.complete and len(traj.tick_ms) == HIGHWAY.steps
    with ws(live.url, token) as page:  # nothing left to drive
        page.send(json.dumps({"type": "begin"}))
        assert until("error", page)["status"] == 409


FAKE_WHEEL = """
window.__pad = {id: "Test wheel (Vendor: 046d Product: c24f)", index: 0, connected: true,
                mapping: "", timestamp: 0, buttons: [], axes: [0, 1, 1, 0]};
navigator.getGamepads = () => [window.__pad];
"""


def test_a_wheel_is_calibrated_once_and_drives_the_car(clocked_site, new_page, shots):
    """The Gamepad API stands in for a wheel and pedals (pedals at rest read +1)."""
    site, clock = clocked_site
    make_study(site.db_url, name="wheel", settings=["highway"], trials_per_setting=1,
               in_person=NO_PRACTICE)  # fmt: skip
    page = new_page(width=1100, height=900)
    page.add_init_script(FAKE_WHEEL)
    page.goto(f"{site.url}/s/wheel")
    page.get_by_role("button", name="I agree to take part").click()
    page.get_by_role("button", name="I have read the instructions").click()
    page.get_by_role("button", name="Set up a wheel or gamepad").click()
    dialog = page.get_by_role("dialog", name="Wheel or gamepad")
    expect(dialog).to_contain_text("Test wheel")
    dialog.get_by_label("Steering axis").select_option("0")
    dialog.get_by_label("Throttle axis").select_option("1")
    dialog.get_by_label("Invert throttle").check()
    dialog.get_by_label("Brake axis").select_option("2")
    dialog.get_by_label("Invert brake").check()
    page.screenshot(path=str(shots / "calibration.png"))
    dialog.get_by_role("button", name="Save for this device").click()
    saved = page.evaluate("localStorage.getItem('influence-gamepad:' + window.__pad.id)")
    assert json.loads(saved)["throttle"] == "1" and json.loads(saved)["throttle_invert"] is True
    token = page.url.rstrip("/").split("/")[-1]
    page.get_by_role("button", name="Start driving").click()
    expect(page.locator("#drive-device")).to_contain_text("Using Test wheel")
    drive = running(site, token)
    clock.settle()
    human = HIGHWAY.human
    page.evaluate("window.__pad.axes[1] = -1")  # throttle pedal to the floor
    until_command(drive, 0.0, human.max_accel)
    steps(clock, HIGHWAY.dt, 25)
    page.evaluate("window.__pad.axes[1] = 1; window.__pad.axes[0] = 0.5")  # off; wheel right
    until_command(drive, -0.5 * human.max_steer, 0.0)
    steps(clock, HIGHWAY.dt, 15)
    page.evaluate("window.__pad.axes[0] = 0")
    until_command(drive, 0.0, 0.0)
    steps(clock, HIGHWAY.dt, HIGHWAY.steps - 41, last=True)
    expect(page.locator("#done")).to_be_visible(timeout=20_000)
    _, found, _ = rows(site.db_url, token)
    u = np.asarray(found[0][1].controls)[:, HUMAN]
    assert np.flatnonzero(u[:, 1] == human.max_accel).tolist() == list(range(1, 26))
    right = np.flatnonzero(np.isclose(u[:, 0], -0.5 * human.max_steer))
    assert right.tolist() == list(range(26, 41))
    assert np.flatnonzero(u[:, 1]).tolist() == list(range(1, 26))
    assert np.flatnonzero(u[:, 0]).tolist() == list(range(26, 41))


def test_the_example_tracker_client_finds_the_drive_and_its_secret_and_feeds_it(clocked):
    live, clock = clocked
    _drone_study(live.db_url, "lab", tracker=True)
    admin = experimenter_token(live)
    token = participant(live.url, "lab")
    pid = rows(live.db_url, token)[0].id
    follow = (live.url, admin, "lab", pid, tracker_client.demo_walk, 1)
    client = threading.Thread(target=tracker_client.follow, args=follow)
    client.start()  # it waits for a drive to begin
    with ws(live.url, token) as page:
        page.send(json.dumps({"type": "begin"}))
        until("start", page)
        drive = running(live, token)
        clock.settle()
        deadline = time.monotonic() + 30
        while drive.live.tracked is None:  # until the client has found the drive and sent
            assert time.monotonic() < deadline, "the tracker client sent nothing"
            time.sleep(0.01)
        steps(clock, DRONE.dt, DRONE.steps - 1, last=True)
        until("end", page)
    client.join(timeout=30)
    assert not client.is_alive()  # the server closed its socket at the drive's end
    ((_, traj),) = stored_drives(live.db_url, token, 1)
    person = np.asarray(traj.states)[2:, HUMAN]
    # The demo walk: along y = 5 m from x = 0.8 m, only ever forwards.
    assert (person[:, 1] == 5.0).all() and person[0, 0] >= 0.8
    assert (np.diff(person[:, 0]) >= 0).all()
