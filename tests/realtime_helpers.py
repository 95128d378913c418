"""What the real-time tests share: studies, participants at a drive, sockets, the clock."""

from __future__ import annotations

import json
import time
from typing import Any

import httpx
import numpy as np
from sqlalchemy import select
from websockets.sync.client import ClientConnection, connect

from server.api.services import services_of
from server.clock import ManualClock
from server.realtime.drives import Running
from server.store.auth import create_experimenter
from server.store.db import make_engine, reader_factory, session_factory, transaction
from server.store.models import Event, Participant, Trajectory, Trial
from server.study.config import StudyConfig
from tests.conftest import LiveServer
from tests.studies import create_open_study

PASSWORD = "correct horse battery"


def make_study(url: str, **fields: Any) -> None:
    engine = make_engine(url)
    with transaction(session_factory(engine)) as s:
        create_open_study(s, StudyConfig(mode="in-person", questions=[], **fields))
    engine.dispose()


def participant(base: str, study: str) -> str:
    """A new participant of ``study``, consented and past the instructions: at a drive."""
    with httpx.Client(base_url=base) as h:
        token = h.post(f"/api/studies/{study}/start", json={"params": {}}).json()["token"]
        h.post(f"/api/p/{token}/consent", json={"request_id": f"c-{token[:10]}", "agree": True})
        h.post(f"/api/p/{token}/instructions", json={"request_id": f"i-{token[:10]}"})
    return token


def experimenter_token(server: LiveServer, username: str = "ada") -> str:
    engine = make_engine(server.db_url)
    with transaction(session_factory(engine)) as s:
        create_experimenter(s, username, PASSWORD, admin=True)
    engine.dispose()
    r = httpx.post(
        f"{server.url}/api/admin/token", json={"username": username, "password": PASSWORD}
    )
    return r.json()["token"]


def rows(url: str, token: str) -> tuple[Participant, list[tuple[Trial, Trajectory]], list[str]]:
    """The participant, their trials with trajectories, and the kinds of their events."""
    engine = make_engine(url)
    try:
        with reader_factory(engine)() as s:
            p = s.scalar(select(Participant).where(Participant.token == token))
            found = s.execute(
                select(Trial, Trajectory)
                .join(Trajectory, Trajectory.trial_id == Trial.id)
                .where(Trial.participant_id == p.id)
                .order_by(Trial.index)
            ).all()
            events = s.scalars(select(Event.kind).where(Event.participant_id == p.id)).all()
            s.expunge_all()
            return p, [tuple(r) for r in found], list(events)
    finally:
        engine.dispose()


def stored_drives(url: str, token: str, n: int) -> list[tuple[Trial, Trajectory]]:
    """Wait until ``n`` drives of the participant are stored (the server stores them as it can)."""
    deadline = time.monotonic() + 60
    while True:
        _, found, _ = rows(url, token)
        if len(found) >= n:
            return found
        if time.monotonic() > deadline:
            raise AssertionError(f"{len(found)} drives stored, waiting for {n}")
        time.sleep(0.05)


def ws(base: str, token: str, suffix: str = "") -> ClientConnection:
    return connect(f"ws://{base.removeprefix('http://')}/ws/p/{token}{suffix}", open_timeout=10)


def until(message_type: str, sock: ClientConnection) -> dict[str, Any]:
    """The next message of ``message_type`` (others skipped)."""
    while True:
        msg = json.loads(sock.recv(timeout=30))
        if msg["type"] == message_type:
            return msg


def running(server: LiveServer, token: str) -> Running:
    """The participant's drive once the server has started it."""
    deadline = time.monotonic() + 30
    while True:
        r = services_of(server.app).drives.get(token)
        if r is not None and r.live is not None:
            return r
        if time.monotonic() > deadline:
            raise AssertionError("the drive did not start")
        time.sleep(0.01)


def until_command(drive: Running, steer: float, accel: float) -> None:
    """Wait until the server holds the person's control ``(steer, accel)``."""
    deadline = time.monotonic() + 30
    while not np.allclose(drive.live.command, [steer, accel]):
        if time.monotonic() > deadline:
            raise AssertionError(f"the server holds {drive.live.command}, not {[steer, accel]}")
        time.sleep(0.005)


def until_tracked(drive: Running, x: float, y: float) -> None:
    """Wait until the server holds the tracked position ``(x, y)``."""
    deadline = time.monotonic() + 30
    while drive.live.tracked != (x, y):
        if time.monotonic() > deadline:
            raise AssertionError(f"the server holds {drive.live.tracked}, not {(x, y)}")
        time.sleep(0.001)


def steps(clock: ManualClock, dt: float, n: int, *, last: bool = False) -> None:
    """Move the server's clock on ``n`` control periods, each stepped before the next.

    ``last``: the final period ends the drive, so nothing goes back to sleep after it.
    """
    for i in range(n):
        clock.advance(dt)
        if not (last and i == n - 1):
            clock.settle()


def drive_at_full_throttle(
    server: LiveServer, clock: ManualClock, token: str, sc: Any
) -> tuple[dict[str, Any], dict[str, Any]]:
    """One whole drive of ``token`` in scenario ``sc``, the throttle held from the first
    step on: the drive's ``start`` and ``end`` messages."""
    with ws(server.url, token) as page:
        page.send(json.dumps({"type": "begin"}))
        start = until("start", page)
        drive = running(server, token)
        clock.settle()
        page.send(json.dumps({"type": "control", "throttle": 1}))
        until_command(drive, 0.0, sc.human.max_accel)
        steps(clock, sc.dt, sc.steps - 1, last=True)
        return start, until("end", page)
