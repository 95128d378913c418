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

Trials are simulated in lockstep batches: a simulation slot that comes free takes
every trial waiting for the same planner (setting, planner, parameters), up to
``MAX_BATCH``, and plans them all in one call a step (``trial.run_trials``), each
exactly as it would be alone. Under load, the trials that queued while the slots
were busy share their planning, so a trial costs less the more participants wait;
alone, a trial starts at once. A participant waiting for a trial puts it at the
front of the queue; warming puts it at the back. ``batch=0`` keeps the path of
before (one trial a task, each outcome planned alone), the baseline of
``influence bench server``.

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
from collections import OrderedDict, deque
from collections.abc import Iterator
from concurrent.futures import Executor, Future, ProcessPoolExecutor, ThreadPoolExecutor
from contextlib import contextmanager
from pathlib import Path

from server.sim import allocator
from server.study.trial import (
    CHOICES,
    Clip,
    Outcome,
    TrialSpec,
    digest,
    run_clip,
    run_outcome,
    run_trials,
)
from server.study.trial_store import RedisTrials

SimulatedTrial = tuple[Clip, dict[str, Outcome]]
# A trial's clip and both outcomes on one core, measured by ``influence bench server``
# (2026-12-21, compiled kernels): 60-77 ms of CPU alone, 37-46 ms each in the lockstep
# batches of 200 participants. The queue (at most ``MAX_PENDING <= MAX_BATCH``) drains
# in about one batch a slot, so a full queue's wait is a batch's, not its trials' one by
# one (0.3 s each, the figure from before lockstep, asked 64 queued trials on PostgreSQL's
# one slot a worker to come back in 19 s, which was that bench's clip tail).
LONE_TRIAL_S = 0.07
BATCHED_TRIAL_S = 0.04
MAX_PENDING = 64
MAX_BATCH = 64  # trials in one lockstep batch (more only lengthen the batch's wait)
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


def queue_wait(pending: int, slots: int) -> int:
    """Whole seconds, 1 to 30, until ``pending`` queued trials are simulated on ``slots``
    simulation slots in lockstep batches: the Retry-After of a full queue."""
    wait = LONE_TRIAL_S + pending * BATCHED_TRIAL_S / max(slots, 1)
    return min(max(math.ceil(wait), 1), 30)


def simulate_trial(spec: TrialSpec) -> SimulatedTrial:
    """The clip and the outcome of every choice, each planned alone: the path before
    lockstep batches, kept as ``influence bench server``'s baseline."""
    clip = run_clip(spec)
    return clip, {choice: run_outcome(spec, clip, choice) for choice in CHOICES}


def simulate_trials(specs: list[TrialSpec]) -> list[SimulatedTrial]:
    """Any trials' clips and outcomes, the alike in lockstep (a top-level function: it
    runs in a pool)."""
    return run_trials(specs)


def simulate_shared(spec: TrialSpec, directory: str) -> SimulatedTrial:
    """One trial through ``directory`` (see ``simulate_shared_trials``)."""
    return simulate_shared_trials([spec], directory)[0]


def simulate_shared_trials(
    specs: list[TrialSpec], directory: str, one_by_one: bool = False
) -> list[SimulatedTrial]:
    """The trials from ``directory`` where a process of this server simulated them, the
    rest simulated here in lockstep and left there (runs in a pool process).

    Each trial's lock file is held while it is simulated, so a process that needs a
    trial another is simulating waits for it and reads its file instead (locks are
    tried without waiting first, and only waited for after this batch, so two
    processes' batches never wait on each other). A file is written under another
    name and renamed, so a reader never sees half of one. The directory is the
    server's own (made private by ``influence serve``), so its pickles are trusted.
    ``one_by_one``: each trial simulated alone (``simulate_trial``, the path before
    batches).
    """
    paths = [shared_path(directory, spec) for spec in specs]
    out: list[SimulatedTrial | None] = [_read(p) for p in paths]
    mine, theirs, locks = [], [], []
    try:
        for i, path in enumerate(paths):
            if out[i] is not None:
                continue
            lock = open(path.with_suffix(".lock"), "a")
            try:
                fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                lock.close()
                theirs.append(i)
                continue
            locks.append(lock)
            out[i] = _read(path)  # finished between the first look and the lock
            if out[i] is None:
                mine.append(i)
        if mine:
            todo = [specs[i] for i in mine]
            made = [simulate_trial(x) for x in todo] if one_by_one else run_trials(todo)
            for i, result in zip(mine, made, strict=True):
                part = paths[i].with_suffix(f".{os.getpid()}.part")
                part.write_bytes(pickle.dumps(result, protocol=pickle.HIGHEST_PROTOCOL))
                os.replace(part, paths[i])
                out[i] = result
                _sweep(Path(directory))
    finally:
        for lock in locks:
            lock.close()
    for i in theirs:  # another process holds the lock: wait for its file
        with open(paths[i].with_suffix(".lock"), "a") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            out[i] = _read(paths[i]) or run_trials([specs[i]])[0]
    return [r for r in out if r is not None]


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


class _Waiting:
    """A trial queued for a simulation slot."""

    __slots__ = ("future", "group", "key", "spec")

    def __init__(self, key: str, spec: TrialSpec, future: Future[SimulatedTrial]) -> None:
        self.key, self.spec, self.future = key, spec, future
        self.group = digest([spec.setting, spec.planner, spec.params])


class TrialCache:
    def __init__(
        self,
        workers: int = 2,
        capacity: int = 512,
        processes: bool = False,
        max_pending: int = MAX_PENDING,
        pool: Executor | None = None,
        shared: str | None = None,
        batch: int = MAX_BATCH,
        store: RedisTrials | None = None,
    ) -> None:
        """``workers``: simulation slots, batches running at once, on ``pool`` (made here
        if None); ``shared``: a directory the server's worker processes share trials in;
        ``batch``: the most trials in one lockstep batch (0: one trial a task, each
        outcome planned alone, the path before batches); ``store``: where the servers
        of every host share their simulated trials."""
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
        self._pending = 0  # queued or simulating (evicted ones too: they still run)
        self._queue: list[_Waiting] = []  # not yet in a batch, the most urgent first
        self._running = 0  # batches on the pool
        self._batch = batch
        # Setting, planner and size of each batch started (the last 1000 of a long run).
        self._batches: deque[tuple[str, str, int]] = deque(maxlen=1000)
        self._shared = shared
        self._store = store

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

    @property
    def batches(self) -> list[tuple[str, str, int]]:
        """Every batch started so far, in order: its setting, planner and trial count."""
        with self._lock:
            return list(self._batches)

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

    def trial(self, spec: TrialSpec, urgent: bool = True) -> Future[SimulatedTrial]:
        """The (possibly running) simulation of a trial; queued if it is not known yet,
        at the front when ``urgent`` (a participant waits for it), else at the back.

        Raises ``Busy`` when it would have to be queued and the queue is full.
        """
        key = self.key(spec)
        with self._lock:
            fut = self._trials.get(key)
            if fut is not None and fut.done() and fut.exception() is None:
                self._trials.move_to_end(key)
                return fut
        if self._store is not None:  # another host's (or worker's) trial
            found = self._store.get(key)
            if found is not None:
                return self._found(key, found)
        if self._shared is not None:
            # Another worker's trial is read here, not in the pool: behind a queue of
            # simulations, a choice would wait for all of them to read one file. Even
            # when this worker has the trial queued itself (it warmed it): the other
            # worker that served the clip has simulated it already, and under load the
            # queued simulation (which will find the file) may be seconds away.
            found = _read(shared_path(self._shared, spec))
            if found is not None:
                return self._found(key, found)
        with self._lock:
            fut = self._trials.get(key)  # started by another thread meanwhile
            if fut is not None and not (fut.done() and fut.exception() is not None):
                if urgent:
                    self._hurry(key)
                return fut
            if self._pending >= self._max_pending:
                raise Busy(queue_wait(self._pending, self._workers))
            fut = Future()
            waiting = _Waiting(key, spec, fut)
            if urgent:
                self._queue.insert(0, waiting)
            else:
                self._queue.append(waiting)
            self._pending += 1
            self._keep(key, fut)
            batches = self._take()
        self._start(batches)
        return fut

    def _found(self, key: str, trial: SimulatedTrial) -> Future[SimulatedTrial]:
        """A trial simulated elsewhere, kept here as done."""
        fut: Future[SimulatedTrial] = Future()
        fut.set_result(trial)
        with self._lock:
            self._keep(key, fut)
        return fut

    def _hurry(self, key: str) -> None:
        """Move a queued trial to the front (under the lock)."""
        for i, w in enumerate(self._queue):
            if w.key == key:
                self._queue.insert(0, self._queue.pop(i))
                return

    def _take(self) -> list[list[_Waiting]]:
        """Batches for the free slots (under the lock): each the most urgent trial and
        every trial queued for the same planner, up to the batch size."""
        batches = []
        while self._queue and self._running < self._workers:
            group = self._queue[0].group
            size = max(self._batch, 1)
            batch = [w for w in self._queue if w.group == group][:size]
            taken = {id(w) for w in batch}
            self._queue = [w for w in self._queue if id(w) not in taken]
            self._running += 1
            head = batch[0].spec
            self._batches.append((head.setting, head.planner, len(batch)))
            batches.append(batch)
        return batches

    def _start(self, batches: list[list[_Waiting]]) -> None:
        """Submit batches to the pool (outside the lock: a pool may call back at once)."""
        for batch in batches:
            specs = [w.spec for w in batch]
            try:
                if self._batch == 0 and self._shared is None:
                    task = _as_list(self._pool.submit(simulate_trial, specs[0]))
                elif self._batch == 0:
                    task = self._pool.submit(simulate_shared_trials, specs, self._shared, True)
                elif self._shared is None:
                    task = self._pool.submit(simulate_trials, specs)
                else:
                    task = self._pool.submit(simulate_shared_trials, specs, self._shared)
            except RuntimeError as exc:  # the pool is shut down
                self._finished(batch, None, exc)
                continue
            task.add_done_callback(lambda t, b=batch: self._finished(b, t, None))

    def _finished(
        self, batch: list[_Waiting], task: Future[list[SimulatedTrial]] | None,
        error: BaseException | None,
    ) -> None:  # fmt: skip
        if task is not None:
            error = task.exception() if not task.cancelled() else RuntimeError("cancelled")
        if error is None and self._store is not None:
            # Shared before anyone is answered: whoever has the trial, every host can read it.
            assert task is not None
            for w, result in zip(batch, task.result(), strict=True):
                self._store.put(w.key, result)
        for i, w in enumerate(batch):
            if w.future.done():  # failed at shutdown
                continue
            if error is not None:
                w.future.set_exception(error)
            else:
                assert task is not None
                w.future.set_result(task.result()[i])
        with self._lock:
            self._pending -= len(batch)
            self._running -= 1
            batches = self._take()
        self._start(batches)

    async def simulated(self, spec: TrialSpec) -> SimulatedTrial:
        """The trial's clip and outcomes, awaited without holding a thread.

        Shielded: a request that goes away (cancelled) must not cancel a simulation
        the cache keeps for the participant's retry, or for another worker.
        """
        return await asyncio.shield(asyncio.wrap_future(self.trial(spec)))

    def warm(self, spec: TrialSpec) -> None:
        """Queue a trial's simulation behind the urgent ones, if the queue has room."""
        try:
            self.trial(spec, urgent=False)
        except Busy:
            pass  # only ever ahead of the participant: it is simulated when asked for

    def shutdown(self) -> None:
        """Fail what waits, stop the simulations: a process pool's are ended, not awaited.

        A running simulation is the cache's work, which whoever waits for it asks for
        again (of another server, or this one restarted). Awaited, a batch under
        SCHED_IDLE on a busy host held a stopping server for minutes.
        """
        with self._lock:
            queued, self._queue = self._queue, []
        for w in queued:
            w.future.set_exception(RuntimeError("the server is shutting down"))
        if isinstance(self._pool, ProcessPoolExecutor):
            _end_processes(self._pool)
        else:  # threads cannot be stopped; the cluster's shutdown does not wait
            self._pool.shutdown(wait=True, cancel_futures=True)
        if self._store is not None:
            self._store.close()


def _end_processes(pool: ProcessPoolExecutor) -> None:
    """Shut ``pool`` down and end its processes now, their running tasks failed.

    Each process is ended and waited for: shut down without waiting, a server stopped by
    SIGTERM left its simulation processes behind. (Python 3.14 has
    ``ProcessPoolExecutor.terminate_workers``; before it the processes are private.)
    """
    processes = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        process.terminate()
    for process in processes:
        process.join()


def _as_list(task: Future[SimulatedTrial]) -> Future[list[SimulatedTrial]]:
    """A future of ``[result]`` for a one-trial task (the path before batches)."""
    out: Future[list[SimulatedTrial]] = Future()

    def done(t: Future[SimulatedTrial]) -> None:
        if t.cancelled():
            out.set_exception(RuntimeError("cancelled"))
        elif t.exception() is not None:
            out.set_exception(t.exception())  # type: ignore[arg-type]
        else:
            out.set_result([t.result()])

    task.add_done_callback(done)
    return out
