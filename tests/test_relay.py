"""The relay between workers on PostgreSQL (LISTEN/NOTIFY): messages reach another
worker's inbox for their drive only, and a worker whose connections the database
dropped hears and sends again once it has reconnected."""

from __future__ import annotations

import asyncio
import time
from concurrent.futures import ThreadPoolExecutor

import psycopg
from sqlalchemy.engine import make_url

from server.realtime.relay import CHANNEL, PostgresRelay, relay_for


def _backends(url: str) -> set[int]:
    """The database's other sessions (the relays' listening and sending connections)."""
    with psycopg.connect(_conninfo(url), autocommit=True) as conn:
        rows = conn.execute(
            "SELECT pid FROM pg_stat_activity WHERE datname = current_database()"
            " AND pid <> pg_backend_pid()"
        ).fetchall()
    return {r[0] for r in rows}


def _listeners(url: str) -> set[int]:
    with psycopg.connect(_conninfo(url), autocommit=True) as conn:
        rows = conn.execute(
            "SELECT pid FROM pg_stat_activity WHERE datname = current_database() AND query = %s",
            (f"LISTEN {CHANNEL}",),
        ).fetchall()
    return {r[0] for r in rows}


def _conninfo(url: str) -> str:
    return make_url(url).set(drivername="postgresql").render_as_string(hide_password=False)


def _drop(url: str, pids: set[int]) -> None:
    with psycopg.connect(_conninfo(url), autocommit=True) as conn:
        for pid in pids:
            conn.execute("SELECT pg_terminate_backend(%s)", (pid,))


async def _until_new_listeners(url: str, old: set[int], n: int) -> None:
    """Wait until ``n`` listening connections other than ``old`` are in."""
    deadline = time.monotonic() + 30
    while len(await asyncio.to_thread(_listeners, url) - old) < n:
        assert time.monotonic() < deadline, "the relays did not listen again"
        await asyncio.sleep(0.05)


def test_a_workers_message_reaches_the_other_workers_inbox_and_again_after_the_database_drops_them(
    pg_url,
):
    async def main() -> None:
        a, b = relay_for(pg_url), relay_for(pg_url)
        assert isinstance(a, PostgresRelay)
        await a.start()
        await b.start()
        try:
            async with a.subscribe("drive-1") as mine, a.subscribe("drive-2") as other:
                await b.publish("drive-1", "position", x=1.5, y=2.0)
                got = await asyncio.wait_for(mine.get(), 30)
                assert got == {"drive": "drive-1", "kind": "position", "x": 1.5, "y": 2.0}
                assert other.queue.empty()
                # The database drops every connection of both relays.
                listening = await asyncio.to_thread(_listeners, pg_url)
                await asyncio.to_thread(_drop, pg_url, await asyncio.to_thread(_backends, pg_url))
                await _until_new_listeners(pg_url, listening, 2)
                await b.publish("drive-1", "ended")  # b's sending connection is new too
                got = await asyncio.wait_for(mine.get(), 30)
                assert got == {"drive": "drive-1", "kind": "ended"}
                assert other.queue.empty()
        finally:
            await a.stop()
            await b.stop()

    # A loop of its own in a thread: the browser tests' Playwright runs one in this thread.
    with ThreadPoolExecutor(1) as thread:
        thread.submit(asyncio.run, main()).result()
