"""The live drives running in this server process: who may start one, and who may feed it.

A drive steps its world ten times a second on the server's clock, so each
one running costs CPU that every other drive shares. Hence at most one
drive per participant (a second page is refused; the first keeps its
drive) and at most ``limit`` per process. Across worker processes the
participant's row holds the drive too (``store.inperson.hold``), and the
row is what any worker finds a drive's tracker secret from
(``store.inperson.feed``).
"""

from __future__ import annotations

from dataclasses import dataclass

from server.realtime.live import LiveTrial
from server.store.errors import StoreError

DEFAULT_LIMIT = 10  # what two cores keep on time (see `influence bench realtime`)
ALREADY_DRIVING = (
    "a drive is already running for this participant on another page or device; it goes on there"
)


class Busy(StoreError):
    """The server is running as many live drives as it may."""

    status = 503


class AlreadyDriving(StoreError):
    status = 409


@dataclass
class Running:
    """One drive: its simulation once it has started."""

    token: str
    index: int | None = None
    practice: bool = False
    live: LiveTrial | None = None
    stored: bool = False


class Drives:
    def __init__(self, limit: int = DEFAULT_LIMIT) -> None:
        if limit < 1:
            raise ValueError("allow at least one live drive per server")
        self.limit = limit
        self._running: dict[str, Running] = {}

    def __len__(self) -> int:
        return len(self._running)

    def claim(self, token: str) -> Running:
        """Reserve the drive of ``token``; raises if it is running elsewhere or the server is full.

        Synchronous on purpose: the event loop cannot switch between the
        check and the reservation, so two pages cannot both win.
        """
        if token in self._running:
            raise AlreadyDriving(ALREADY_DRIVING)
        if len(self._running) >= self.limit:
            raise Busy(
                f"this server is running as many live drives as it can ({self.limit}); "
                "try again in a minute"
            )
        running = Running(token)
        self._running[token] = running
        return running

    def release(self, running: Running) -> None:
        if self._running.get(running.token) is running:
            del self._running[running.token]

    def get(self, token: str) -> Running | None:
        return self._running.get(token)
