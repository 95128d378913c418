"""The server's sense of time, injectable: the wall clock it stores and the clock drives tick on.

Everything that depends on elapsed time (a participant timing out, a live
drive's 10 Hz deadlines) reads it from a ``Clock`` handed to the app, so a
test can move time on by exactly what it needs instead of sleeping and
hoping the machine kept up. ``SystemClock`` is the real one;
``ManualClock`` only moves when told to.
"""

from __future__ import annotations

import asyncio
import threading
import time
from datetime import UTC, datetime, timedelta
from typing import Protocol

# Deadlines are sums of float periods: ones within a nanosecond of the clock are due.
_EPS = 1e-9


class Clock(Protocol):
    def now(self) -> datetime:
        """The current UTC time, for stored timestamps and time-outs."""
        ...

    def monotonic(self) -> float:
        """Seconds on a clock that never goes back, for deadlines."""
        ...

    async def sleep_until(self, deadline: float) -> None:
        """Return once ``monotonic()`` has reached ``deadline``."""
        ...


class SystemClock:
    def now(self) -> datetime:
        return datetime.now(UTC)

    def monotonic(self) -> float:
        return time.monotonic()

    async def sleep_until(self, deadline: float) -> None:
        delay = deadline - time.monotonic()
        if delay > 0:
            await asyncio.sleep(delay)


SYSTEM = SystemClock()


class ManualClock:
    """A clock that stands still until ``advance`` moves it (from any thread).

    Tasks sleeping on it wake when it passes their deadline. ``settle``
    lets a test wait until the woken work has run and gone back to sleep,
    so "advance one control period" means "exactly one tick was stepped".
    """

    def __init__(self, start: datetime = datetime(2026, 1, 5, 9, 0, tzinfo=UTC)) -> None:
        self._start = start
        self._t = 0.0
        self._changed = threading.Condition()
        self._sleepers: list[tuple[float, asyncio.AbstractEventLoop, asyncio.Future[None]]] = []

    def now(self) -> datetime:
        with self._changed:
            return self._start + timedelta(seconds=self._t)

    def monotonic(self) -> float:
        with self._changed:
            return self._t

    async def sleep_until(self, deadline: float) -> None:
        loop = asyncio.get_running_loop()
        with self._changed:
            if deadline <= self._t + _EPS:
                return
            entry = (deadline, loop, loop.create_future())
            self._sleepers.append(entry)
            self._changed.notify_all()
        try:
            await entry[2]
        finally:
            with self._changed:
                self._sleepers.remove(entry)
                self._changed.notify_all()

    def advance(self, seconds: float) -> None:
        with self._changed:
            self._t += seconds
            due = [(lp, f) for deadline, lp, f in self._sleepers if deadline <= self._t + _EPS]
        for loop, fut in due:
            loop.call_soon_threadsafe(_wake, fut)

    def settle(self, timeout: float = 30.0) -> None:
        """Block until some task sleeps past the current time (the woken work is done)."""
        with self._changed:
            if not self._changed.wait_for(
                lambda: any(d > self._t + _EPS for d, _, _ in self._sleepers), timeout
            ):
                raise TimeoutError("nothing went back to sleep on the clock")


def _wake(fut: asyncio.Future[None]) -> None:
    if not fut.done():
        fut.set_result(None)
