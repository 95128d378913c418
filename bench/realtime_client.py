"""The driving side of ``influence bench realtime``: N live sessions at once, in one process.

Prints JSON: the participants' tokens, the intervals between the ticks as
they arrived here, and the worker process that took each session's socket.
Run by ``bench.realtime`` in a process of its own, so the clients do not
share the server's interpreter.
"""

from __future__ import annotations

import argparse
import asyncio
import itertools
import json
import random
import time

import httpx
from websockets.asyncio.client import connect


def _participant(client: httpx.Client, study: str) -> str:
    token = client.post(f"/api/studies/{study}/start", json={"params": {}}).json()["token"]
    client.post(f"/api/p/{token}/consent", json={"request_id": f"c-{token[:12]}", "agree": True})
    client.post(f"/api/p/{token}/instructions", json={"request_id": f"i-{token[:12]}"})
    return token


async def _session(url: str, token: str, seed: int) -> tuple[list[float], str]:
    rng = random.Random(seed)
    arrivals = []
    async with connect(f"{url.replace('http', 'ws', 1)}/ws/p/{token}", open_timeout=30) as ws:
        worker = ws.response.headers.get("x-worker", "")
        await ws.send(json.dumps({"type": "begin"}))
        while True:
            msg = json.loads(await ws.recv())
            if msg["type"] == "tick":
                arrivals.append(time.perf_counter())
                steer = rng.uniform(-0.2, 0.2)
                await ws.send(json.dumps({"type": "control", "steer": steer, "throttle": 0.6}))
            elif msg["type"] == "end":
                return [1e3 * (b - a) for a, b in itertools.pairwise(arrivals)], worker
            elif msg["type"] == "error":
                raise RuntimeError(msg["detail"])


async def _all(url: str, tokens: list[str]) -> list[tuple[list[float], str]]:
    return await asyncio.gather(*(_session(url, t, i) for i, t in enumerate(tokens)))


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--url", required=True)
    parser.add_argument("--study", required=True)
    parser.add_argument("--n", type=int, required=True)
    args = parser.parse_args()
    with httpx.Client(base_url=args.url, timeout=60) as client:
        tokens = [_participant(client, args.study) for _ in range(args.n)]
    sessions = asyncio.run(_all(args.url, tokens))
    print(
        json.dumps(
            {
                "tokens": tokens,
                "arrival_intervals_ms": [s[0] for s in sessions],
                "workers": [s[1] for s in sessions],
            }
        )
    )


if __name__ == "__main__":
    main()
