"""Simulate trials ahead of the participant: the clip and the outcome of each choice.

The seed and the planner memory fix everything, so while a participant
reads the instructions or watches a clip the server simulates the clip and
both possible outcomes, and only the chosen one is committed. The cache is
per process and only an accelerator: any worker recomputes the same numbers
on a miss. With ``processes=True`` the simulations run in worker processes,
so they use every core instead of contending for one interpreter lock.

The queue is bounded: with ``max_pending`` simulations waiting or running,
warming skips (it only ever runs ahead) and a trial a participant needs now
raises ``Busy``, which the API answers with 503 and a Retry-After; so a
flood of arrivals can delay a real participant's clip by seconds, not by
the flood's length.
"""

from __future__ import annotations

import math
import multiprocessing
import threading
from collections import OrderedDict
from concurrent.futures import Executor, Future, ProcessPoolExecutor, ThreadPoolExecutor

from server.sim import allocator
from server.study.trial import CHOICES, Clip, Outcome, TrialSpec, digest, run_clip, run_outcome

SimulatedTrial = tuple[Clip, dict[str, Outcome]]
SIMULATION_S = 0.3  # a trial's clip and both outcomes, about, on one core
MAX_PENDING = 64


class Busy(Exception):
    """Too many simulations are queued; ``retry_after`` seconds is a fair wait."""

    def __init__(self, retry_after: int) -> None:
        super().__init__("the server is busy simulating trials; try again in a moment")
        self.retry_after = retry_after


def simulate_trial(spec: TrialSpec) -> SimulatedTrial:
    """The clip and the outcome of every choice (a top-level function: it runs in a pool)."""
    clip = run_clip(spec)
    return clip, {choice: run_outcome(spec, clip, choice) for choice in CHOICES}


class TrialCache:
    def __init__(
        self,
        workers: int = 2,
        capacity: int = 512,
        processes: bool = False,
        max_pending: int = MAX_PENDING,
        pool: Executor | None = None,
    ) -> None:
        """``pool``: simulate on this executor of ``workers`` (made here if None)."""
        self._pool: Executor
        if pool is not None:
            self._pool = pool
        elif processes:
            # spawn: forking a process that runs server threads can copy held locks.
            ctx = multiprocessing.get_context("spawn")
            self._pool = ProcessPoolExecutor(
                max_workers=workers, mp_context=ctx, initializer=allocator.tune
            )
        else:
            self._pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="trial")
        self._workers = workers
        self._lock = threading.Lock()
        self._trials: OrderedDict[str, Future[SimulatedTrial]] = OrderedDict()
        self._capacity = capacity
        self._max_pending = max_pending
        self._pending = 0  # submitted and not done (evicted ones too: they still run)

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
            if fut is not None and not (fut.done() and fut.exception() is not None):
                self._trials.move_to_end(key)
                return fut
            if self._pending >= self._max_pending:
                wait = self._pending * SIMULATION_S / self._workers
                raise Busy(min(max(math.ceil(wait), 1), 30))
            fut = self._pool.submit(simulate_trial, spec)
            self._pending += 1
            self._trials[key] = fut
            while len(self._trials) > self._capacity:
                self._trials.popitem(last=False)
        fut.add_done_callback(self._done)  # outside the lock: it may run at once, and take it
        return fut

    def clip(self, spec: TrialSpec) -> Clip:
        return self.trial(spec).result()[0]

    def outcome(self, spec: TrialSpec, choice: str) -> Outcome:
        return self.trial(spec).result()[1][choice]

    def warm(self, spec: TrialSpec) -> None:
        """Start simulating a trial in the background, if the queue has room."""
        try:
            self.trial(spec)
        except Busy:
            pass  # only ever ahead of the participant: it is simulated when asked for

    def shutdown(self) -> None:
        self._pool.shutdown(wait=False, cancel_futures=True)
