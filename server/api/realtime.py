"""Real-time sessions over WebSocket: the server steps the interaction on its own clock.

``/ws/p/{token}``: the participant's page. It sends ``{"type": "begin"}`` to
start the current drive (a practice run or a trial), then controls
(``{"type": "control", ...}``, see ``server.realtime.live``) whenever they
change; the server answers ``start``, one ``tick`` per control step with the
new poses, and ``end`` with the outcome and the participant's next state.
One drive per participant runs at a time: a second page's ``begin`` is
refused (409) and the first page keeps its drive; a server at its limit
of live drives refuses with 503.

``/ws/p/{token}/input?secret=...``: the lab's motion tracker, for studies
with ``in_person.tracker``. It feeds ``{"type": "position", "x": ...,
"y": ...}`` into the drive running now, and is refused before the
handshake completes unless it presents that drive's tracker secret (the
experimenter reads it from ``GET /api/admin/studies/{name}/participants/
{id}/tracker``; see ``server/realtime/tracker_client.py``). It is closed
when the drive ends. Only this socket may send positions.

A drive runs in the worker process that took its page's socket; the
tracker's socket and the admin request may land on any worker. The
participant's row holds the drive and gives its secret, and the positions
and the drive's end cross between workers through ``server.realtime.relay``
(LISTEN/NOTIFY on PostgreSQL). The robot plans in ``server.realtime.planning``'s
processes, each step's plan asked for as soon as the step before is taken.
Every handshake's answer names the worker (``x-worker``), as HTTP answers do.

Every socket's messages are JSON objects of at most a few KB, read at a
bounded rate (``server.realtime.limits``); anything malformed is answered
with an ``error`` message and the drive goes on.

A tick is late when its step is taken more than 10% of the control period
after its deadline (the wait for the robot's plan included); deadlines are
absolute, so one late tick does not shift the rest.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from concurrent.futures import BrokenExecutor
from typing import Any

import numpy as np
from fastapi import APIRouter, WebSocket, WebSocketDisconnect

from server.api.services import ServicesDep, services_of
from server.api.state import state_of
from server.clock import Clock
from server.realtime.drives import ALREADY_DRIVING, AlreadyDriving, Running
from server.realtime.limits import DRIVE_BURST, DRIVE_RATE, BadMessage, Pace, receive
from server.realtime.live import LiveTrial, tracked_position
from server.realtime.planning import LiveRobot
from server.realtime.relay import Inbox
from server.sim import scenarios
from server.store import inperson
from server.store.errors import StoreError
from server.study.steps import PracticeStep

router = APIRouter()
log = logging.getLogger(__name__)
LATE = 0.1  # of the control period
GONE = (WebSocketDisconnect, RuntimeError)  # the peer left (or the socket is already closed)


async def _error(ws: WebSocket, detail: str, status: int | None = None) -> None:
    msg: dict[str, Any] = {"type": "error", "detail": detail}
    if status is not None:
        msg["status"] = status
    await ws.send_json(msg)


async def _receive(ws: WebSocket, pace: Pace, live: LiveTrial, gone: asyncio.Event) -> None:
    """Feed the page's messages into the running drive until it ends or the page goes."""
    try:
        while True:
            try:
                msg = await receive(ws, pace)
                _apply_control(live, msg)
            except (BadMessage, ValueError) as exc:
                await _error(ws, str(exc))
    except GONE:
        gone.set()


def _apply_control(live: LiveTrial, msg: dict[str, Any]) -> None:
    kind = msg.get("type")
    if kind == "control":
        live.set_input(msg)
    elif kind == "position":
        raise ValueError(
            "positions come from the lab's motion tracker (its own socket), not from this page"
        )
    elif kind != "begin":
        raise ValueError(f"unknown message type {kind!r}; send control")


async def _drive(ws: WebSocket, token: str, pace: Pace) -> bool:
    """Run the current drive; False if the page disconnected during it."""
    app = ws.app
    running = services_of(app).drives.claim(token)  # before any await: two pages cannot both win
    try:
        return await _run(ws, token, pace, running)
    finally:
        services_of(app).drives.release(running)


async def _run(ws: WebSocket, token: str, pace: Pace, running: Running) -> bool:
    app = ws.app

    def current() -> tuple[Any, str, int, Any, bool]:
        with services_of(app).readers() as session:
            return inperson.next_drive(session, token)

    # Database work runs in threads: a blocked event loop would delay every session's ticks.
    p, setting, seed, spec, tracked = await asyncio.to_thread(current)
    sc = scenarios.get(setting)
    factory = services_of(app).sessions
    # This process's registry refused a second page here; the row refuses one in another.
    instance = services_of(app).instance
    until = await asyncio.to_thread(inperson.hold, factory, token, sc.steps * sc.dt, instance)
    if until is None:
        raise AlreadyDriving(ALREADY_DRIVING)
    drive = inperson.drive_key(token, until)
    try:
        return await _step_and_store(ws, token, pace, running, p, sc, seed, spec, tracked, drive)
    finally:
        if not running.stored:  # storing frees the participant; else it is freed here
            await asyncio.to_thread(inperson.let_go, factory, token, instance)
        if tracked:  # once the row is free: a tracker that comes later is refused by it
            try:
                await services_of(app).relay.publish(drive, "ended")
            except Exception:  # the tracker's socket then stays open until it leaves
                log.exception("could not tell the workers that drive %s ended", drive)


async def _step_and_store(
    ws: WebSocket, token: str, pace: Pace, running: Running, p: Any, sc: Any, seed: int,
    spec: Any, tracked: bool, drive: str,
) -> bool:  # fmt: skip
    """Step the drive on the clock and store it; False if the page left during it."""
    app = ws.app
    at = p.step
    practice = spec is None
    index = at.run if isinstance(at, PracticeStep) else getattr(at, "index", 0)
    running.index, running.practice = index, practice
    live = LiveTrial(sc, seed, spec)
    robot = None if practice else await services_of(app).planning.robot(spec, seed)
    try:
        async with contextlib.AsyncExitStack() as stack:
            if tracked:  # the tracker's positions, from whichever worker took its socket
                inbox = await stack.enter_async_context(services_of(app).relay.subscribe(drive))
                stack.push_async_callback(_stop, asyncio.create_task(_tracked(inbox, live)))
            running.live = live
            lost = await _step(ws, pace, live, robot, practice, index, len(p.schedule), tracked)
        memory_after = {} if robot is None else await robot.end(np.asarray(live.states))
    except BaseException:
        if robot is not None:
            await robot.drop()
        raise
    gone = lost is None
    complete = live.done and lost is False
    # Measured off the loop: the other drives' ticks wait for nothing a drive's end does.
    result = await asyncio.to_thread(live.result, memory_after)
    factory = services_of(app).sessions
    if practice:
        p = await asyncio.to_thread(
            inperson.record_practice, factory, token, index, result.points, complete
        )
    else:
        p, _ = await asyncio.to_thread(
            inperson.record_drive,
            factory,
            token,
            index,
            spec,
            result,
            live.tick_ms,
            live.late,
            complete,
        )
    running.stored = True
    if lost:
        await _error(ws, "the robot's planner stopped; this drive is stored as incomplete", 503)
    if complete:
        after = await asyncio.to_thread(state_of, ws, p)
        await ws.send_json(
            {
                "type": "end",
                "practice": practice,
                "points": result.points,
                "outcome": result.metrics,
                "late_ticks": live.late,
                "state": after.model_dump(),
            }
        )
    return not gone


async def _step(
    ws: WebSocket, pace: Pace, live: LiveTrial, robot: LiveRobot | None, practice: bool,
    index: int, of: int, tracked: bool,
) -> bool | None:  # fmt: skip
    """Send the start, then step the drive on the clock to its end.

    Returns False when the drive ran to its end, None when the page left, True when the
    robot's planning process was lost.
    """
    app = ws.app
    sc = live.sc
    pace.driving()
    gone = asyncio.Event()
    # Planned while the page is told: the first step is taken at once.
    plan = None if robot is None else robot.plan(live.states[-1], 0)
    try:
        await ws.send_json(
            {
                "type": "start",
                "practice": practice,
                "index": index,
                "of": of,
                "setting": sc.name,
                "scenario": services_of(app).geometry[sc.name],
                "dt": sc.dt,
                "steps": sc.steps,
                "tracker": tracked,
                "state": live.frame(),
            }
        )
        receiver = asyncio.create_task(_receive(ws, pace, live, gone))
        if plan is not None:
            # The drive's clock starts once the robot's first control is in (the page shows
            # the start until the first tick). Started when the start was sent, step 0's
            # deadline came before a fresh robot's first plan could: step 0 was late in 23
            # of 25 drives at 25 sessions, the late share's largest part.
            await asyncio.wait((plan,))
        clock = services_of(app).clock
        t0 = clock.monotonic()
        try:
            for t in range(sc.steps):
                deadline = t0 + t * sc.dt
                await _until(clock, deadline, gone)
                if gone.is_set():
                    return None
                try:
                    u_robot = np.zeros(2) if plan is None else await plan
                except BrokenExecutor:
                    plan = None
                    return True
                # The tick starts once the robot's control is in: its lateness counts too.
                now = clock.monotonic()
                late = now - deadline > LATE * sc.dt
                frame = live.step(u_robot, 1000.0 * (now - t0), late)
                # The robot's next control depends only on the state just reached.
                plan = None if robot is None or live.done else robot.plan(live.states[-1], t + 1)
                try:
                    await ws.send_json(
                        {"type": "tick", "step": t + 1, "state": frame, "late": late}
                    )
                except GONE:
                    return None
            return False
        finally:
            await _stop(receiver)
    finally:
        if plan is not None:  # a plan ahead of a drive that ended early: let it finish
            with contextlib.suppress(Exception):
                await plan


async def _stop(task: asyncio.Task[Any]) -> None:
    task.cancel()
    with contextlib.suppress(asyncio.CancelledError):
        await task


async def _tracked(inbox: Inbox, live: LiveTrial) -> None:
    """Take the tracker's positions into the drive as they arrive."""
    while True:
        msg = await inbox.get()
        if msg.get("kind") == "position":
            with contextlib.suppress(ValueError):  # checked by the tracker's worker already
                live.set_tracked(msg)


async def _until(clock: Clock, deadline: float, gone: asyncio.Event) -> None:
    """Sleep to the tick's deadline, or less if the page leaves: its drive is stored at once."""
    sleeping = asyncio.ensure_future(clock.sleep_until(deadline))
    leaving = asyncio.ensure_future(gone.wait())
    await asyncio.wait((sleeping, leaving), return_when=asyncio.FIRST_COMPLETED)
    for task in (sleeping, leaving):
        task.cancel()


@router.websocket("/ws/p/{token}")
async def drive(ws: WebSocket, services: ServicesDep, token: str) -> None:
    await ws.accept(headers=_worker(ws))
    pace = Pace(services.clock)
    try:
        while True:
            try:
                msg = await receive(ws, pace)
            except BadMessage as exc:
                await _error(ws, str(exc))
                continue
            if msg.get("type") != "begin":
                await _error(ws, 'send {"type": "begin"} to drive')
                continue
            try:
                if not await _drive(ws, token, pace):
                    return
            except StoreError as exc:
                await _error(ws, exc.message, exc.status)
            finally:
                pace.driving(False)
    except GONE:
        return


@router.websocket("/ws/p/{token}/input")
async def feed(ws: WebSocket, token: str, secret: str | None = None) -> None:
    """Positions from the lab's motion tracker for the drive running now (its secret required).

    Any worker takes this socket: the drive is found from the participant's row and its
    positions reach the drive's worker through the relay, which also brings its end.
    """
    app = ws.app

    def running_feed() -> inperson.Feed | None:
        with services_of(app).readers() as session:
            return inperson.feed(session, token, services_of(app).clock.now())

    found = await asyncio.to_thread(running_feed)
    if found is None or not found.admits(secret):
        # Refused before the handshake completes: nothing is read from an unknown sender.
        await ws.close(code=1008, reason="no drive of this link takes this tracker")
        return
    relay = services_of(app).relay
    async with relay.subscribe(found.drive) as inbox:
        # Asked again now that the drive's end would reach this socket: one that ended in
        # between has freed the row before it said so.
        again = await asyncio.to_thread(running_feed)
        if again is None or again.drive != found.drive:
            await ws.close(code=1008, reason="no drive of this link takes this tracker")
            return
        await ws.accept(headers=_worker(ws))
        ender = asyncio.create_task(_close_at_end(ws, inbox))
        pace = Pace(services_of(app).clock, DRIVE_RATE, DRIVE_BURST)
        sc = scenarios.get(found.setting)
        try:
            while True:
                try:
                    msg = await receive(ws, pace)
                    if msg.get("type") != "position":
                        raise ValueError(
                            'the tracker sends {"type": "position", "x": ..., "y": ...}'
                        )
                    x, y = tracked_position(sc, msg)
                    await relay.publish(found.drive, "position", x=x, y=y)
                except (BadMessage, ValueError) as exc:
                    await _error(ws, str(exc))
        except GONE:
            return
        finally:
            await _stop(ender)


async def _close_at_end(ws: WebSocket, inbox: Inbox) -> None:
    while (await inbox.get()).get("kind") != "ended":
        pass
    with contextlib.suppress(*GONE):
        await ws.close(code=1000, reason="the drive has ended")


def _worker(ws: WebSocket) -> list[tuple[bytes, bytes]]:
    """The handshake's answer names the worker process, as the HTTP answers do."""
    return [(b"x-worker", services_of(ws.app).worker.encode())]
