"""A hostile script for the tests: N sockets on one participant's link in a process of its own.

Each socket asks to drive, then sends 200 controls a second (the page sends
at most 20), until this process's stdin closes. Prints one JSON line once
every socket has its first answer: ``{"first": ["start" | "<status>", ...]}``.
A process of its own, so the flood does not share the server's interpreter.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import sys

from websockets.asyncio.client import connect

# Messages a second per socket, sent a second's worth at a time: a flood to the server
# (the page sends at most 20 a second), and few wake-ups for this process, which shares
# the machine's cores with the server under test as a remote sender would not.
RATE = BURST = 200


async def _socket(
    url: str, token: str, first: list[str], all_in: asyncio.Event, stop: asyncio.Event
) -> None:
    sock = await connect(f"{url}/ws/p/{token}", open_timeout=30)
    try:
        await sock.send(json.dumps({"type": "begin"}))
        answer = json.loads(await sock.recv())
        first.append("start" if answer["type"] == "start" else str(answer.get("status")))
        await all_in.wait()
        message = json.dumps({"type": "control", "throttle": 1, "steer": 0.3})
        while not stop.is_set():  # RATE a second: far past what the server reads of them
            for _ in range(BURST):
                await sock.send(message)
            await asyncio.sleep(BURST / RATE)
    finally:
        # No closing handshake: it would queue behind everything the server has yet to read.
        sock.transport.abort()


async def _main(url: str, token: str, n: int) -> None:
    all_in, stop, first = asyncio.Event(), asyncio.Event(), []
    tasks = [asyncio.create_task(_socket(url, token, first, all_in, stop)) for _ in range(n)]
    while len(first) < n and not any(t.done() for t in tasks):
        await asyncio.sleep(0.01)
    all_in.set()
    print(json.dumps({"first": first}), flush=True)
    await asyncio.get_running_loop().run_in_executor(None, sys.stdin.read)
    stop.set()
    await asyncio.gather(*tasks, return_exceptions=True)


if __name__ == "__main__":
    parser = argparse.ArgumentParser()
    parser.add_argument("--url", required=True)
    parser.add_argument("--token", required=True)
    parser.add_argument("--sockets", type=int, default=40)
    args = parser.parse_args()
    asyncio.run(_main(args.url, args.token, args.sockets))
