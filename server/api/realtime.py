"""Real-time sessions over WebSocket: the server steps the interaction on its own clock.

``/ws/p/{token}``: the participant's page. It sends ``{"type": "begin"}`` to
start the current drive (a practice run or a trial), then controls
(``{"type": "control", ...}``, see ``server.realtime.live``) whenever they
change; the server answers ``start``, one ``tick`` per control step with the
new poses, and ``end`` with the outcome and the participant's next state.
``/ws/p/{token}/input``: a second connection that only feeds input into the
running drive, e.g. a lab's motion tracker sending ``{"type": "position",
"x": ..., "y": ...}`` (see ``server/realtime/tracker_client.py``).

A tick is late when it starts more than 10% of the control period after its
deadline; deadlines are absolute, so one late tick does not shift the rest.
"""

from __future__ import annotations

import asyncio
import contextlib
from typing import Any

from fastapi import APIRouter, WebSocket, WebSocketDisconnect

from server.api.participant import state_of
from server.realtime.live import LiveTrial
from server.sim import scenarios
from server.store import inperson
from server.store.errors import StoreError

router = APIRouter()
LATE = 0.1  # of the control period


async def _receive(ws: WebSocket, live: LiveTrial, gone: asyncio.Event) -> None:
    """Feed the page's messages into the running drive until it ends or the page goes."""
    try:
        while True:
            msg = await ws.receive_json()
            try:
                _apply(live, msg)
            except ValueError as exc:
                await ws.send_json({"type": "error", "detail": str(exc)})
    except (WebSocketDisconnect, RuntimeError):
        gone.set()


def _apply(live: LiveTrial, msg: Any) -> None:
    if not isinstance(msg, dict):
        raise ValueError("messages are JSON objects with a type")
    kind = msg.get("type")
    if kind == "control":
        live.set_input(msg)
    elif kind == "position":
        live.set_tracked(msg)
    elif kind != "begin":
        raise ValueError(f"unknown message type {kind!r}; send control or position")


async def _drive(ws: WebSocket, token: str) -> bool:
    """Run the current drive; False if the page disconnected during it."""
    app = ws.app

    def current() -> tuple[Any, str, int, Any]:
        with app.state.readers() as session:
            return inperson.next_drive(session, token)

    # Database work runs in threads: a blocked event loop would delay every session's ticks.
    p, setting, seed, spec = await asyncio.to_thread(current)
    practice, index = spec is None, p.step.get("index", p.step.get("run"))
    sc = scenarios.get(setting)
    live = LiveTrial(sc, seed, spec)
    app.state.live[token] = live
    gone = asyncio.Event()
    await ws.send_json(
        {
            "type": "start",
            "practice": practice,
            "index": index,
            "of": len(p.schedule),
            "setting": setting,
            "scenario": app.state.geometry[setting],
            "dt": sc.dt,
            "steps": sc.steps,
            "state": live.frame(),
        }
    )
    receiver = asyncio.create_task(_receive(ws, live, gone))
    clock = app.state.clock
    t0 = clock.monotonic()
    try:
        for t in range(sc.steps):
            deadline = t0 + t * sc.dt
            await clock.sleep_until(deadline)
            if gone.is_set():
                break
            now = clock.monotonic()
            late = now - deadline > LATE * sc.dt
            u_robot = await asyncio.to_thread(live.robot_control)
            frame = live.step(u_robot, 1000.0 * (now - t0), late)
            try:
                await ws.send_json({"type": "tick", "step": t + 1, "state": frame, "late": late})
            except (WebSocketDisconnect, RuntimeError):
                gone.set()
                break
    finally:
        receiver.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await receiver
        app.state.live.pop(token, None)
    complete = live.done and not gone.is_set()
    result = live.result()
    factory = app.state.sessions
    if practice:
        p = await asyncio.to_thread(
            inperson.record_practice, factory, token, index, result["points"], complete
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
    if complete:
        after = await asyncio.to_thread(state_of, ws, p)
        await ws.send_json(
            {
                "type": "end",
                "practice": practice,
                "points": result["points"],
                "outcome": result["metrics"],
                "late_ticks": live.late,
                "state": after.model_dump(),
            }
        )
    return complete


@router.websocket("/ws/p/{token}")
async def drive(ws: WebSocket, token: str) -> None:
    await ws.accept()
    try:
        while True:
            msg = await ws.receive_json()
            if not isinstance(msg, dict) or msg.get("type") != "begin":
                await ws.send_json({"type": "error", "detail": 'send {"type": "begin"} to drive'})
                continue
            try:
                if not await _drive(ws, token):
                    return
            except StoreError as exc:
                await ws.send_json({"type": "error", "status": exc.status, "detail": exc.message})
    except WebSocketDisconnect:
        return


@router.websocket("/ws/p/{token}/input")
async def feed(ws: WebSocket, token: str) -> None:
    """Input from another device (a motion tracker) for the drive running now."""
    await ws.accept()
    try:
        while True:
            msg = await ws.receive_json()
            live = ws.app.state.live.get(token)
            if live is None:
                await ws.send_json({"type": "error", "detail": "no drive is running for this link"})
                continue
            try:
                _apply(live, msg)
            except ValueError as exc:
                await ws.send_json({"type": "error", "detail": str(exc)})
    except WebSocketDisconnect:
        return
