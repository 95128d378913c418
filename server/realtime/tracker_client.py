"""An example motion-tracker client for the drone crossing (run it beside the lab's tracker).

It streams the tracked person's position into the drive running for a
participant's link, over ``/ws/p/<token>/input``, at the control rate:

    python -m server.realtime.tracker_client --url ws://HOST:8000 --token TOKEN --demo

Replace ``positions()`` with a reader of your tracker (e.g. an HTC Vive
Tracker through OpenVR, or a motion-capture SDK), converted to the room's
metres with x, y in the world frame the scenario uses (drone: a 10 m x 10 m
room, the person crossing along +x). ``--demo`` walks a straight line
instead, at 1.2 m/s.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Iterator

from websockets.sync.client import connect


def demo_walk(x0: float = 0.8, y: float = 5.0, speed: float = 1.2, dt: float = 0.1) -> Iterator:
    x = x0
    while True:
        yield x, y
        x = min(x + speed * dt, 9.9)


def stream(url: str, token: str, positions: Iterator, dt: float = 0.1, seconds: float = 12.0):  # type: ignore[no-untyped-def]
    """Send ``{"type": "position", "x", "y"}`` every ``dt`` seconds for ``seconds``."""
    with connect(f"{url.rstrip('/')}/ws/p/{token}/input") as ws:
        end = time.monotonic() + seconds
        next_at = time.monotonic()
        for x, y in positions:
            if time.monotonic() > end:
                break
            ws.send(json.dumps({"type": "position", "x": round(x, 4), "y": round(y, 4)}))
            next_at += dt
            time.sleep(max(0.0, next_at - time.monotonic()))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--url", default="ws://127.0.0.1:8000")
    parser.add_argument("--token", required=True, help="the participant's token (/p/<token>)")
    parser.add_argument("--demo", action="store_true", help="walk a straight line")
    parser.add_argument("--seconds", type=float, default=12.0)
    args = parser.parse_args()
    if not args.demo:
        raise SystemExit("connect your tracker in positions(); --demo walks a straight line")
    stream(args.url, args.token, demo_walk(), seconds=args.seconds)


if __name__ == "__main__":
    main()
