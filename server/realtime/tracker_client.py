"""An example motion-tracker client for the drone crossing (run it beside the lab's tracker).

Each drive of a tracker study has a secret of its own, shown to the
experimenter, never on the participant's page. This client signs in as an
experimenter (a bearer token from ``POST /api/admin/token``), waits for the
participant's next drive, reads its secret from
``GET /api/admin/studies/{study}/participants/{id}/tracker``, and streams the
tracked person's position over ``/ws/p/<token>/input?secret=...`` at the
control rate until the server closes the socket at the drive's end; then it
waits for the next drive:

    INFLUENCE_TOKEN=exp_... python -m server.realtime.tracker_client \\
        --url http://HOST:8000 --study demo-drone --participant 12 --demo

Replace ``positions()`` with a reader of your tracker (e.g. an HTC Vive
Tracker through OpenVR, or a motion-capture SDK), converted to the room's
metres with x, y in the world frame the scenario uses (drone: a 10 m x 10 m
room, the person crossing along +x). ``--demo`` walks a straight line
instead, at 1.2 m/s.
"""

from __future__ import annotations

import argparse
import json
import os
import time
import urllib.error
import urllib.request
from collections.abc import Callable, Iterator
from typing import Any

from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

Positions = Callable[[], Iterator[tuple[float, float]]]


def demo_walk(x0: float = 0.8, y: float = 5.0, speed: float = 1.2, dt: float = 0.1) -> Iterator:
    x = x0
    while True:
        yield x, y
        x = min(x + speed * dt, 9.9)


def running_drive(url: str, token: str, study: str, participant: int) -> dict[str, Any] | None:
    """The participant's running drive and its tracker secret; None while none is running."""
    request = urllib.request.Request(
        f"{url.rstrip('/')}/api/admin/studies/{study}/participants/{participant}/tracker",
        headers={"authorization": f"Bearer {token}", "accept": "application/json"},
    )
    try:
        with urllib.request.urlopen(request, timeout=10) as r:
            return json.load(r)
    except urllib.error.HTTPError as exc:
        if exc.code == 409:
            return None
        raise


def stream(ws_url: str, positions: Iterator[tuple[float, float]], dt: float = 0.1) -> int:
    """Send ``{"type": "position", "x", "y"}`` every ``dt`` s until the server ends the drive."""
    sent = 0
    with connect(ws_url, open_timeout=10) as ws:
        next_at = time.monotonic()
        try:
            for x, y in positions:
                ws.send(json.dumps({"type": "position", "x": round(x, 4), "y": round(y, 4)}))
                sent += 1
                next_at += dt
                time.sleep(max(0.0, next_at - time.monotonic()))
        except ConnectionClosed:
            pass  # the drive ended
    return sent


def follow(
    url: str, token: str, study: str, participant: int, positions: Positions, drives: int
) -> None:
    """Feed ``drives`` drives of the participant, one after another."""
    ws_base = "ws" + url.removeprefix("http")
    last = None
    for _ in range(drives):
        while True:
            drive = running_drive(url, token, study, participant)
            if drive is not None and (drive["drive"], drive["practice"]) != last:
                break
            time.sleep(0.2)
        last = (drive["drive"], drive["practice"])
        print(f"feeding drive {drive['drive']}{' (practice)' if drive['practice'] else ''}")
        stream(ws_base.rstrip("/") + drive["path"], positions())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--url", default="http://127.0.0.1:8000")
    parser.add_argument("--study", required=True)
    parser.add_argument("--participant", type=int, required=True, help="participant id (monitor)")
    parser.add_argument("--drives", type=int, default=1_000_000, help="stop after this many")
    parser.add_argument("--demo", action="store_true", help="walk a straight line")
    args = parser.parse_args()
    token = os.environ.get("INFLUENCE_TOKEN")
    if not token:
        raise SystemExit("set INFLUENCE_TOKEN to an experimenter's bearer token")
    if not args.demo:
        raise SystemExit("connect your tracker in positions(); --demo walks a straight line")
    follow(args.url, token, args.study, args.participant, demo_walk, args.drives)


if __name__ == "__main__":
    main()
