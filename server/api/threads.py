"""The threads that run the server's blocking work (database calls), in two pools.

Sync routes and dependencies run on anyio's default pool; the trial routes' database
calls (the clip's lookup, the choice's read and commit) have a pool of their own, so a
burst of arrivals waiting in turn for the study's lock (allocation) cannot hold every
thread while participants who are already choosing wait for one.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial
from typing import Any, TypeVar

import anyio
import anyio.to_thread
from fastapi import Request

from server.api.services import services_of
from server.store.db import POOL_SIZE

GENERAL = 30  # anyio's default is 40
TRIALS = 10
# Every thread can hold a connection at once: a thread that waits for a connection only
# another thread's request could return might wait for ever (see server.store.db).
assert GENERAL + TRIALS <= POOL_SIZE

T = TypeVar("T")


def trial_limiter() -> anyio.CapacityLimiter:
    """The trial routes' pool (one per app: a limiter belongs to one event loop)."""
    return anyio.CapacityLimiter(TRIALS)


def size_general_pool() -> None:
    """Give the running event loop's default pool ``GENERAL`` threads."""
    anyio.to_thread.current_default_thread_limiter().total_tokens = GENERAL


async def for_trial(request: Request, fn: Callable[..., T], *args: Any, **kwargs: Any) -> T:
    """``fn(*args, **kwargs)`` on a thread of the trial routes' pool."""
    return await anyio.to_thread.run_sync(
        partial(fn, *args, **kwargs), limiter=services_of(request.app).trial_threads
    )
