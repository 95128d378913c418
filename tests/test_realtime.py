"""In-person mode over a real WebSocket: driving in Chromium, disconnects, a tracked crossing."""

from __future__ import annotations

import json
import threading
import time

import httpx
import numpy as np
import pytest
from playwright.sync_api import expect
from sqlalchemy import select
from websockets.sync.client import connect

from server.humans import training
from server.sim import scenarios
from server.store.db import make_engine, reader_factory, session_factory, transaction
from server.store.models import Event, Participant, Trajectory, Trial
from server.store.studies import create_study
from server.store.trajectories import complete_drives
from server.study.config import ConditionConfig, InPersonConfig, StudyConfig

HIGHWAY = scenarios.get("highway")


def _study(url: str, **fields) -> None:
    engine = make_engine(url)
    with transaction(session_factory(engine)) as s:
        create_study(s, StudyConfig(mode="in-person", questions=[], **fields))
    engine.dispose()


def _participant(base: str, study: str) -> str:
    with httpx.Client(base_url=base) as h:
        token = h.post(f"/api/studies/{study}/start", json={"params": {}}).json()["token"]
        h.post(f"/api/p/{token}/consent", json={"request_id": f"c-{token[:10]}", "agree": True})
        h.post(f"/api/p/{token}/instructions", json={"request_id": f"i-{token[:10]}"})
    return token


def _rows(url: str, token: str) -> tuple[Participant, list[tuple[Trial, Trajectory]], list]:
    engine = make_engine(url)
    try:
        with reader_factory(engine)() as s:
            p = s.scalar(select(Participant).where(Participant.token == token))
            rows = s.execute(
                select(Trial, Trajectory)
                .join(Trajectory, Trajectory.trial_id == Trial.id)
                .where(Trial.participant_id == p.id)
                .order_by(Trial.index)
            ).all()
            events = s.scalars(select(Event.kind).where(Event.participant_id == p.id)).all()
            s.expunge_all()
            return p, [tuple(r) for r in rows], list(events)
    finally:
        engine.dispose()


def _ws(base: str, token: str, suffix: str = ""):  # type: ignore[no-untyped-def]
    return connect(f"ws://{base.removeprefix('http://')}/ws/p/{token}{suffix}", open_timeout=10)


def _until(message_type: str, ws) -> dict:  # type: ignore[no-untyped-def]
    while True:
        msg = json.loads(ws.recv(timeout=30))
        if msg["type"] == message_type:
            return msg


def test_a_driver_in_chromium_drives_a_live_trial_with_the_keyboard(site, new_page, shots):
    _study(
        site.db_url,
        name="live",
        settings=["highway"],
        trials_per_setting=1,
        in_person=InPersonConfig(practice_points=None),
    )
    page = new_page(width=1100, height=850)
    page.goto(f"{site.url}/s/live")
    page.get_by_role("button", name="I agree to take part").click()
    page.get_by_role("button", name="I have read the instructions").click()
    expect(page.locator("#drive-heading")).to_have_text("Drive 1 of 1")
    token = page.url.rstrip("/").split("/")[-1]
    page.get_by_role("button", name="Start driving").click()
    expect(page.locator("#drive-status")).to_have_text("Drive!")
    page.keyboard.down("ArrowUp")  # accelerate for 3 s
    page.wait_for_timeout(3000)
    page.screenshot(path=str(shots / "driving.png"))
    page.keyboard.up("ArrowUp")
    page.keyboard.down("ArrowDown")  # then brake for 1 s
    page.wait_for_timeout(1000)
    page.keyboard.up("ArrowDown")
    expect(page.locator("#done")).to_be_visible(timeout=20_000)
    expect(page.locator("#done-heading")).to_have_text("Thank you")
    page.screenshot(path=str(shots / "done.png"))
    assert page.errors == []

    p, rows, _ = _rows(site.db_url, token)
    assert p.status == "completed" and len(rows) == 1
    trial, traj = rows[0]
    controls = np.asarray(traj.controls)[:, 1]  # the human's (steer, accel) per step
    speed = np.asarray(traj.states)[:, 1, 3]
    assert traj.complete and len(traj.tick_ms) == HIGHWAY.steps
    throttle = np.flatnonzero(controls[:, 1] == HIGHWAY.human.max_accel)
    brake = np.flatnonzero(controls[:, 1] == HIGHWAY.human.min_accel)
    # The key presses reached the car: about 3 s of throttle, then about 1 s of braking.
    assert 20 <= len(throttle) <= 35 and 5 <= len(brake) <= 14
    assert throttle.max() < brake.min()
    top = HIGHWAY.human.max_speed
    assert speed[throttle.max() + 1] > min(speed[throttle.min()] + 2, top - 0.01)  # it sped up
    assert speed[brake.max() + 1] < speed[brake.min()] - 1  # ... and slowed down
    assert trial.outcome["complete"] is True


def test_a_disconnect_mid_drive_stores_it_incomplete_and_loses_nothing_else(live):
    _study(
        live.db_url,
        name="cut",
        settings=["highway"],
        trials_per_setting=2,
        in_person=InPersonConfig(practice_points=None),
    )
    token = _participant(live.url, "cut")
    with _ws(live.url, token) as ws:
        ws.send(json.dumps({"type": "begin"}))
        _until("start", ws)
        ws.send(json.dumps({"type": "control", "throttle": 1}))
        for _ in range(20):
            _until("tick", ws)
    # The page is gone mid-drive; the server stores what happened and moves on.
    for _ in range(100):
        p, rows, events = _rows(live.db_url, token)
        if rows:
            break
        time.sleep(0.1)
    assert p.step == {"kind": "drive", "index": 1}
    ((trial, traj),) = rows
    assert not traj.complete and trial.outcome["complete"] is False and trial.points == 0
    assert 20 <= len(traj.tick_ms) <= 23 and len(traj.states) == len(traj.tick_ms) + 1
    assert "drive-incomplete" in events
    with _ws(live.url, token) as ws:  # reconnecting, the session goes on with the next drive
        ws.send(json.dumps({"type": "begin"}))
        start = _until("start", ws)
        assert start["index"] == 1
        end = _until("end", ws)
        assert end["state"]["step"] == {"kind": "done", "outcome": "completed"}
    p, rows, _ = _rows(live.db_url, token)
    assert [(t.index, j.complete) for t, j in rows] == [(0, False), (1, True)]
    assert p.status == "completed"
    # Cloning learns from the live drives, the incomplete one left out.
    engine = make_engine(live.db_url)
    with reader_factory(engine)() as s:
        drives = complete_drives(s, "cut", "highway")
    engine.dispose()
    assert [d["interaction"] for d in drives] == [2]
    policy = training.from_drives(drives, "first:4", "highway", "study cut")
    assert policy.meta["samples"] == HIGHWAY.steps and policy.meta["synthetic"] is False


def _walk(tracker, start: list[float], dt: float, done: threading.Event) -> None:  # type: ignore[no-untyped-def]
    """The lab's tracker: a person walking +x at 1.2 m/s, sampled at 10 Hz."""
    k = 0
    while not done.is_set():
        k += 1
        x = min(start[0] + 0.12 * k, 9.9)
        tracker.send(json.dumps({"type": "position", "x": x, "y": start[1]}))
        time.sleep(dt)


@pytest.mark.parametrize("db_url", ["sqlite"], indirect=True)
def test_the_drone_crossing_runs_from_a_tracker_stream(live):
    _study(
        live.db_url,
        name="drone",
        settings=["drone"],
        trials_per_setting=1,
        conditions=[
            ConditionConfig(name="stackelberg"),
            ConditionConfig(name="belief-entropy", planner="belief-entropy"),
        ],
        within=["stackelberg", "belief-entropy"],
        in_person=InPersonConfig(practice_points=None),
    )
    token = _participant(live.url, "drone")
    sc = scenarios.get("drone")
    for _ in range(2):
        with _ws(live.url, token) as page, _ws(live.url, token, "/input") as tracker:
            page.send(json.dumps({"type": "begin"}))
            start = _until("start", page)
            done = threading.Event()
            walker = threading.Thread(
                target=_walk, args=(tracker, start["state"][1][:2], sc.dt, done)
            )
            walker.start()
            end = _until("end", page)
            done.set()
            walker.join()
            assert end["type"] == "end" and "robot_reversed_s" in end["outcome"]
    p, rows, _ = _rows(live.db_url, token)
    assert p.status == "completed" and [t.condition for t, _ in rows] == sorted(
        ["stackelberg", "belief-entropy"], key=[r["condition"] for r in p.schedule].index
    )
    for trial, traj in rows:
        person = np.asarray(traj.states)[:, 1]
        # The stored path is the tracked one: it walked +x along its line at about 1.2 m/s.
        assert person[-1, 0] - person[0, 0] > 6 and np.ptp(person[:, 1]) < 1e-6
        assert traj.complete and trial.outcome["robot_reversed_s"] >= 0


@pytest.mark.parametrize("db_url", ["sqlite"], indirect=True)
def test_bad_messages_get_an_error_and_the_drive_goes_on(live):
    _study(
        live.db_url,
        name="bad",
        settings=["highway"],
        trials_per_setting=1,
        in_person=InPersonConfig(practice_points=None),
    )
    token = _participant(live.url, "bad")
    with _ws(live.url, "not-a-token") as ws:
        ws.send(json.dumps({"type": "begin"}))
        err = _until("error", ws)
        assert err["status"] == 404 and "unknown participant link" in err["detail"]
    with _ws(live.url, token) as ws:
        ws.send(json.dumps({"type": "hello"}))
        assert "begin" in _until("error", ws)["detail"]
        ws.send(json.dumps({"type": "begin"}))
        _until("start", ws)
        ws.send(json.dumps({"type": "control", "steer": "left"}))
        assert "steer must be a number" in _until("error", ws)["detail"]
        ws.send(json.dumps({"type": "position", "x": 1, "y": 1}))
        assert "walking person" in _until("error", ws)["detail"]
        end = _until("end", ws)
        assert end["state"]["status"] == "completed"
    with _ws(live.url, token) as ws:  # nothing left to drive
        ws.send(json.dumps({"type": "begin"}))
        assert _until("error", ws)["status"] == 409


FAKE_WHEEL = """
window.__pad = {id: "Test wheel (Vendor: 046d Product: c24f)", index: 0, connected: true,
                mapping: "", timestamp: 0, buttons: [], axes: [0, 1, 1, 0]};
navigator.getGamepads = () => [window.__pad];
"""


def test_a_wheel_is_calibrated_once_and_drives_the_car(site, new_page, shots):
    """The Gamepad API stands in for a wheel and pedals (pedals at rest read +1)."""
    _study(
        site.db_url,
        name="wheel",
        settings=["highway"],
        trials_per_setting=1,
        in_person=InPersonConfig(practice_points=None),
    )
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
    page.evaluate("window.__pad.axes[1] = -1")  # throttle pedal to the floor
    page.wait_for_timeout(2500)
    page.evaluate("window.__pad.axes[1] = 1; window.__pad.axes[0] = 0.5")  # off; wheel right
    page.wait_for_timeout(1500)
    page.evaluate("window.__pad.axes[0] = 0")
    expect(page.locator("#done")).to_be_visible(timeout=20_000)
    _, rows, _ = _rows(site.db_url, token)
    u = np.asarray(rows[0][1].controls)[:, 1]
    full = np.flatnonzero(u[:, 1] == HIGHWAY.human.max_accel)
    right = np.flatnonzero(np.isclose(u[:, 0], -0.5 * HIGHWAY.human.max_steer))
    assert 15 <= len(full) <= 30 and 8 <= len(right) <= 20
    assert full.max() < right.min()
