"""A server process's heartbeat, and the sweep of dead processes' drives that rides on it.

Each process (each worker of each ``influence serve``) beats every ``beat_s`` in
``server_instances`` and then cuts the live drives of processes that have not beaten
for ``dead_after_s`` (``cut_drives``), so a host that dies has its drives stored as
incomplete by the survivors, whether or not any server starts after it.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging

from sqlalchemy.orm import Session, sessionmaker

from server.api.cut_drives import store_cut_drives
from server.store import instances

log = logging.getLogger(__name__)


class Heartbeat:
    """The beating and sweeping of one process, as an asyncio task of its event loop."""

    def __init__(
        self,
        factory: sessionmaker[Session],
        readers: sessionmaker[Session],
        beat_s: float,
        dead_after_s: float,
    ) -> None:
        self.factory, self.readers = factory, readers
        self.beat_s, self.dead_after_s = beat_s, dead_after_s
        self.instance = instances.register(factory)
        self._task: asyncio.Task[None] | None = None

    def sweep(self) -> int:
        """Beat, then store the drives of dead processes as cut; how many were cut."""
        instances.beat(self.factory, self.instance)
        cut = store_cut_drives(self.factory, self.readers, self.instance, self.dead_after_s)
        instances.forget_dead(self.factory, self.dead_after_s)
        return cut

    async def _run(self) -> None:
        while True:
            await asyncio.sleep(self.beat_s)
            try:  # a database that is briefly away costs a beat, not the heartbeat
                cut = await asyncio.to_thread(self.sweep)
            except Exception:
                log.exception("heartbeat of server process %s failed", self.instance)
                continue
            if cut:
                log.warning("stored %d live drive(s) of a dead server process as cut", cut)

    def start(self) -> Heartbeat:
        self._task = asyncio.get_running_loop().create_task(self._run())
        return self

    async def stop(self) -> None:
        """Stop beating and leave the register: this process's drives have all ended."""
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
        await asyncio.to_thread(instances.retire, self.factory, self.instance)
