"""Trial simulations on a Dask cluster: the engine ``simulate`` and ``reproduce`` use,
behind the ``concurrent.futures.Executor`` face the trial cache submits to.

With ``influence serve --scheduler tcp://HOST:PORT`` every server process, on every
host, sends its trials to one cluster instead of to processes of its own, so simulation
capacity is added by adding cluster workers, not cores on the web hosts. Tasks are
*pure* (keyed by the trial's function and spec): a trial that two hosts ask for while
either still holds it is simulated once on the cluster and handed to both.
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import Executor, Future
from typing import Any


def reachable(address: str, timeout_s: float = 10.0) -> str | None:
    """Why trials cannot run on the scheduler at ``address``, or None if they can."""
    try:
        from distributed import Client
    except ImportError:
        return "--scheduler needs Dask's distributed: pip install -e '.[cluster]'"
    try:
        with Client(address, timeout=timeout_s, set_as_default=False) as client:
            if not client.nthreads():
                return f"the Dask scheduler at {address} has no workers"
    except (OSError, TimeoutError, ValueError) as exc:
        return f"cannot reach the Dask scheduler at {address}: {exc}"
    return None


class DaskPool(Executor):
    """A Dask client's executor that owns its client (closed on shutdown)."""

    def __init__(self, address: str, timeout_s: float = 30.0) -> None:
        from distributed import Client

        self._client = Client(address, timeout=timeout_s, set_as_default=False)
        self._executor = self._client.get_executor(pure=True)

    @property
    def threads(self) -> int:
        """The cluster's worker threads now (for the cache's wait estimates)."""
        return max(1, sum(self._client.nthreads().values()))

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Future[Any]:
        return self._executor.submit(fn, *args, **kwargs)

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        self._executor.shutdown(wait=wait and not cancel_futures)
        self._client.close()
