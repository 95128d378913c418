"""A request's phases in its ``Server-Timing`` header (the W3C's), for the choice route.

A participant's wait for the outcome of a choice is what the load benchmark measures;
these say where the server spent it (the bots read them, and so do a browser's
developer tools), apart from the time the request spent queued before the route ran.
"""

from __future__ import annotations

import time


class Phases:
    """Durations of consecutive phases, each from the previous mark (or the start)."""

    def __init__(self) -> None:
        self._last = time.perf_counter()
        self.ms: dict[str, float] = {}

    def mark(self, name: str) -> None:
        now = time.perf_counter()
        self.ms[name] = 1e3 * (now - self._last)
        self._last = now

    def header(self) -> str:
        return ", ".join(f"{name};dur={ms:.1f}" for name, ms in self.ms.items())


def parse(header: str) -> dict[str, float]:
    """A ``Server-Timing`` header's durations by name (entries without one left out)."""
    out = {}
    for entry in header.split(","):
        name, *params = (part.strip() for part in entry.split(";"))
        for p in params:
            if p.startswith("dur="):
                try:
                    out[name] = float(p.removeprefix("dur="))
                except ValueError:
                    pass
    return out
