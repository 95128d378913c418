"""Messages between the sockets of one drive, whichever worker process holds each.

A drive runs in the worker that took its page's socket; the lab's motion
tracker may connect to any worker. The tracker's worker publishes each
position for the drive, and the drive's worker publishes the drive's end
(so the tracker's socket is closed). What carries them:

- PostgreSQL: the database's own LISTEN/NOTIFY. Every worker listens on one
  channel on a connection of its own and hands each notification to the
  sockets of this process that wait for its drive; publishing is one
  ``pg_notify`` on a second connection. Notifications are not stored: one
  published while a worker's listening connection is down is lost to it
  (positions come ten times a second; a tracker that misses an end stays
  open until it leaves).
- SQLite: one server process by design, so the messages stay in it.

A message is a small JSON object with the drive's key (``server.store.inperson``
derives it from the drive's hold), ``kind`` and its fields.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
from collections import defaultdict
from collections.abc import AsyncIterator
from typing import Any, Protocol

import psycopg
from sqlalchemy.engine import make_url

CHANNEL = "influence_live"
INBOX = 256  # messages a slow reader may fall behind by; the oldest go first
RECONNECT_S = 1.0

log = logging.getLogger(__name__)


class Inbox:
    """The messages for one drive, as they arrive; a full inbox drops its oldest."""

    def __init__(self) -> None:
        self.queue: asyncio.Queue[dict[str, Any]] = asyncio.Queue(INBOX)

    def put(self, msg: dict[str, Any]) -> None:
        if self.queue.full():
            self.queue.get_nowait()
        self.queue.put_nowait(msg)

    async def get(self) -> dict[str, Any]:
        return await self.queue.get()


class Relay(Protocol):
    async def start(self) -> None: ...

    async def stop(self) -> None: ...

    async def publish(self, drive: str, kind: str, **fields: Any) -> None: ...

    def subscribe(self, drive: str) -> contextlib.AbstractAsyncContextManager[Inbox]: ...


class _Inboxes:
    """This process's inboxes by drive."""

    def __init__(self) -> None:
        self._by_drive: dict[str, set[Inbox]] = defaultdict(set)

    def deliver(self, msg: dict[str, Any]) -> None:
        for inbox in list(self._by_drive.get(msg.get("drive", ""), ())):
            inbox.put(msg)

    @contextlib.asynccontextmanager
    async def subscribe(self, drive: str) -> AsyncIterator[Inbox]:
        inbox = Inbox()
        self._by_drive[drive].add(inbox)
        try:
            yield inbox
        finally:
            self._by_drive[drive].discard(inbox)
            if not self._by_drive[drive]:
                del self._by_drive[drive]


class LocalRelay(_Inboxes):
    """Within one process (SQLite's single worker)."""

    async def start(self) -> None:
        pass

    async def stop(self) -> None:
        pass

    async def publish(self, drive: str, kind: str, **fields: Any) -> None:
        self.deliver({"drive": drive, "kind": kind, **fields})


class PostgresRelay(_Inboxes):
    """Across worker processes, through PostgreSQL's LISTEN/NOTIFY."""

    def __init__(self, conninfo: str) -> None:
        super().__init__()
        self.conninfo = conninfo
        self._listener: asyncio.Task[None] | None = None
        self._sender: psycopg.AsyncConnection[Any] | None = None
        self._sending = asyncio.Lock()

    async def _connect(self) -> psycopg.AsyncConnection[Any]:
        return await psycopg.AsyncConnection.connect(self.conninfo, autocommit=True)

    async def start(self) -> None:
        first = await self._connect()  # fails the server's start if the database is away
        await first.execute(f"LISTEN {CHANNEL}")
        self._listener = asyncio.create_task(self._listen(first))

    async def _listen(self, conn: psycopg.AsyncConnection[Any] | None) -> None:
        try:
            while True:
                try:
                    if conn is None:
                        conn = await self._connect()
                        await conn.execute(f"LISTEN {CHANNEL}")
                    async for note in conn.notifies():
                        try:
                            self.deliver(json.loads(note.payload))
                        except ValueError:
                            log.warning("a notification on %s that is not JSON", CHANNEL)
                except psycopg.Error:  # the connection's: terminated, lost, closed
                    log.warning("lost the connection listening on %s; reconnecting", CHANNEL)
                    if conn is not None:
                        with contextlib.suppress(Exception):
                            await conn.close()
                    conn = None
                    await asyncio.sleep(RECONNECT_S)
        finally:
            if conn is not None:
                with contextlib.suppress(Exception):
                    await conn.close()

    async def publish(self, drive: str, kind: str, **fields: Any) -> None:
        payload = json.dumps({"drive": drive, "kind": kind, **fields})
        async with self._sending:
            for attempt in (1, 2):  # a connection lost since the last message: once more
                try:
                    if self._sender is None or self._sender.closed:
                        self._sender = await self._connect()
                    await self._sender.execute("SELECT pg_notify(%s, %s)", (CHANNEL, payload))
                    return
                except (psycopg.OperationalError, psycopg.InterfaceError):
                    self._sender = None
                    if attempt == 2:
                        raise

    async def stop(self) -> None:
        if self._listener is not None:
            self._listener.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._listener
        if self._sender is not None:
            await self._sender.close()


def relay_for(db_url: str) -> Relay:
    """LISTEN/NOTIFY on PostgreSQL; within the process on SQLite."""
    if not db_url.startswith("postgresql"):
        return LocalRelay()
    conninfo = make_url(db_url).set(drivername="postgresql").render_as_string(hide_password=False)
    return PostgresRelay(conninfo)
