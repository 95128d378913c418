"""Simulate trials ahead of the participant: the clip and the outcome of each choice.

The seed and the planner memory fix everything, so while a participant
reads the instructions or watches a clip the server simulates the clip and
both possible outcomes, and only the chosen one is committed. The cache is
per process and only an accelerator: any worker recomputes the same numbers
on a miss. With ``processes=True`` the simulations run in worker processes,
so they use every core instead of contending for one interpreter lock.

With ``shared=DIR`` (``influence serve --workers N`` makes one directory per server)
the worker processes of one server share what they simulated: each simulated trial is
left in DIR as a file named by its key, and a process that needs a trial another is
simulating waits on that trial's lock file instead of simulating it again. A
participant's requests land on any worker, so without it the worker that takes the
choice is often not the one that simulated the clip, and simulates the whole trial
again while the participant waits.

The queue is bounded: with ``max_pending`` simulations waiting or running,
warming skips (it only ever runs ahead) and a trial a participant needs now
raises ``Busy``, which the API answers with 503 and a Retry-After; so a
flood of arrivals can delay a real participant's clip by seconds, not by
the flood's length.
"""

from __future__ import annotations

import asyncio
import fcntl
import math
import multiprocessing
import os
import pickle
import shutil
import tempfile
import threading
import time
from collections import OrderedDict
from collections.abc import Iterator
from concurrent.futures import Executor, Future, ProcessPoolExecutor, ThreadPoolExecutor
from contextlib import contextmanager
from pathlib import Path

from server.sim import allocator
from server.study.trial import Clip, Outcome, TrialSpec, digest, run_clip, run_outcomes

SimulatedTrial = tuple[Clip, dict[str, Outcome]]
SIMULATION_S = 0.3  # a trial's clip and both outcomes, about, on one core
MAX_PENDING = 64
# The simulation processes yield the cores to the server and the database: a request's
# few milliseconds of work come first, the simulations take every cycle left over. At
# the same priority, a choice's commit waited behind whole planning steps for a core.
# Linux's SCHED_IDLE says exactly that (a niced process still takes a share of a core
# from a busy server, ~10% at nice 10, and the live drives' planners compete with it);
# where it is refused, nice.
NICENESS = 10
SHARED_KEEP_S = 3600.0  # a shared trial file older than this is deleted (trials take minutes)
SWEEP_EVERY = 256  # trials written between two sweeps of old files


class Busy(Exception):
    """Too many simulations are queued; ``retry_after`` seconds is a fair wait."""

    def __init__(self, retry_after: int) -> None:
        super().__init__("the server is busy simulating trials; try again in a moment")
        self.retry_after = retry_after


def simulate_trial(spec: TrialSpec) -> SimulatedTrial:
    """The clip and the outcome of every choice (a top-level function: it runs in a pool)."""
    clip = run_clip(spec)
    return clip, run_outcomes(spec, clip)


def simulate_shared(spec: TrialSpec, directory: str) -> SimulatedTrial:
    """The trial from ``directory`` if a process of this server simulated it, else
    simulated here and left there (runs in a pool process).

    The trial's lock file is held while it is simulated, so a second process that
    needs it waits for the first and reads its file; the file is written under another
    name and renamed, so a reader never sees half of one. The directory is the
    server's own (made private by ``influence serve``), so its pickles are trusted.
    """
    path = shared_path(directory, spec)
    found = _read(path)
    if found is not None:
        return found
    with open(path.with_suffix(".lock"), "a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        found = _read(path)
        if found is not None:
            return found
        result = simulate_trial(spec)
        part = path.with_suffix(f".{os.getpid()}.part")
        part.write_bytes(pickle.dumps(result, protocol=pickle.HIGHEST_PROTOCOL))
        os.replace(part, path)
    _sweep(Path(directory))
    return result


@contextmanager
def shared_directory(given: str = "") -> Iterator[str]:
    """``given``, or a private temporary directory removed afterwards: where one server's
    worker processes share their simulated trials."""
    if given:
        Path(given).mkdir(parents=True, exist_ok=True)
        yield given
        return
    made = tempfile.mkdtemp(prefix="influence-trials-")  # mode 0700: this user's only
    try:
        yield made
    finally:
        shutil.rmtree(made, ignore_errors=True)


def shared_path(directory: str, spec: TrialSpec) -> Path:
    return Path(directory) / f"{TrialCache.key(spec)}.trial"


def _read(path: Path) -> SimulatedTrial | None:
    try:
        return pickle.loads(path.read_bytes())
    except FileNotFoundError:
        return None


_written = 0


def _sweep(directory: Path, now: float | None = None) -> int:
    """Delete the shared files older than ``SHARED_KEEP_S`` every ``SWEEP_EVERY`` trials
    this process wrote; returns how many were deleted."""
    global _written
    _written += 1
    if _written % SWEEP_EVERY:
        return 0
    return sweep(directory, (now or time.time()) - SHARED_KEEP_S)


def sweep(directory: Path, before: float) -> int:
    """Delete the trial and lock files in ``directory`` last changed before ``before``."""
    deleted = 0
    for f in directory.iterdir():
        try:
            if f.stat().st_mtime < before:
                f.unlink()
                deleted += 1
        except FileNotFoundError:  # another process swept it first
            pass
    return deleted


def _start_pool_process() -> None:
    allocator.tune()
    try:
        os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
    except (AttributeError, OSError):  # not Linux, or not allowed
        os.nice(NICENESS)


class TrialCache:
    def __init__(
        self,
        workers: int = 2,
        capacity: int = 512,
        processes: bool = False,
        max_pending: int = MAX_PENDING,
        pool: Executor | None = None,
        shared: str | None = None,
    ) -> None:
        """``pool``: simulate on this executor of ``workers`` (made here if None);
        ``shared``: a directory the server's worker processes share trials in."""
        self._pool: Executor
        if pool is not None:
            self._pool = pool
        elif processes:
            # spawn: forking a process that runs server threads can copy held locks.
            ctx = multiprocessing.get_context("spawn")
            self._pool = ProcessPoolExecutor(
                max_workers=workers, mp_context=ctx, initializer=_start_pool_process
            )
        else:
            self._pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="trial")
        self._workers = workers
        self._lock = threading.Lock()
        self._trials: OrderedDict[str, Future[SimulatedTrial]] = OrderedDict()
        self._capacity = capacity
        self._max_pending = max_pending
        self._pending = 0  # submitted and not done (evicted ones too: they still run)
        self._shared = shared

    @property
    def pending(self) -> int:
        """Simulations waiting or running."""
        with self._lock:
            return self._pending

    @property
    def known(self) -> int:
        """Trials simulated or simulating (what the cache holds)."""
        with self._lock:
            return len(self._trials)

    def _done(self, _: Future[SimulatedTrial]) -> None:
        with self._lock:
            self._pending -= 1

    def _keep(self, key: str, fut: Future[SimulatedTrial]) -> None:
        """Hold ``fut`` as the newest trial, dropping the oldest past capacity (under the
        lock)."""
        self._trials[key] = fut
        self._trials.move_to_end(key)
        while len(self._trials) > self._capacity:
            self._trials.popitem(last=False)

    @staticmethod
    def key(spec: TrialSpec) -> str:
        return digest([spec.setting, spec.planner, spec.params, spec.seed, spec.memory])

    def trial(self, spec: TrialSpec) -> Future[SimulatedTrial]:
        """The (possibly running) simulation of a trial; started if it is not known yet.

        Raises ``Busy`` when it would have to start and the queue is full.
        """
        key = self.key(spec)
        with self._lock:
            fut = self._trials.get(key)
            if fut is not None and fut.done() and fut.exception() is None:
                self._trials.move_to_end(key)
                return fut
        if self._shared is not None:
            # Another worker's trial is read here, not in the pool: behind a queue of
            # simulations, a choice would wait for all of them to read one file. Even
            # when this worker has the trial queued itself (it warmed it): the other
            # worker that served the clip has simulated it already, and under load the
            # queued simulation (which will find the file) may be seconds away.
            found = _read(shared_path(self._shared, spec))
            if found is not None:
                fut = Future()
                fut.set_result(found)
                with self._lock:
                    self._keep(key, fut)
                return fut
        with self._lock:
            fut = self._trials.get(key)  # started by another thread meanwhile
            if fut is not None and not (fut.done() and fut.exception() is not None):
                return fut
            if self._pending >= self._max_pending:
                wait = self._pending * SIMULATION_S / self._workers
                raise Busy(min(max(math.ceil(wait), 1), 30))
            if self._shared is None:
                fut = self._pool.submit(simulate_trial, spec)
            else:
                fut = self._pool.submit(simulate_shared, spec, self._shared)
            self._pending += 1
            self._keep(key, fut)
        fut.add_done_callback(self._done)  # outside the lock: it may run at once, and take it
        return fut

    async def simulated(self, spec: TrialSpec) -> SimulatedTrial:
        """The trial's clip and outcomes, awaited without holding a thread.

        Shielded: a request that goes away (cancelled) must not cancel a simulation
        the cache keeps for the participant's retry, or for another worker.
        """
        return await asyncio.shield(asyncio.wrap_future(self.trial(spec)))

    def warm(self, spec: TrialSpec) -> None:
        """Start simulating a trial in the background, if the queue has room."""
        try:
            self.trial(spec)
        except Busy:
            pass  # only ever ahead of the participant: it is simulated when asked for

    def shutdown(self) -> None:
        # Waits for the running simulations (a second or so) and the processes: with
        # wait=False a server stopped by SIGTERM left its simulation processes behind.
        self._pool.shutdown(wait=True, cancel_futures=True)
