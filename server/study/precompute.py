"""Simulate trials ahead of the participant: the clip and the outcome of each choice.

The seed and the planner memory fix everything, so while a participant
reads the instructions or watches a clip the server simulates the clip and
both possible outcomes, and only the chosen one is committed. The cache is
per process and only an accelerator: any worker recomputes the same numbers
on a miss. With ``processes=True`` the simulations run in worker processes,
so they use every core instead of contending for one interpreter lock.
"""

from __future__ import annotations

import multiprocessing
import threading
from collections import OrderedDict
from concurrent.futures import Executor, Future, ProcessPoolExecutor, ThreadPoolExecutor

from server.study.trial import CHOICES, Clip, Outcome, TrialSpec, digest, run_clip, run_outcome

SimulatedTrial = tuple[Clip, dict[str, Outcome]]


def simulate_trial(spec: TrialSpec) -> SimulatedTrial:
    """The clip and the outcome of every choice (a top-level function: it runs in a pool)."""
    clip = run_clip(spec)
    return clip, {choice: run_outcome(spec, clip, choice) for choice in CHOICES}


class TrialCache:
    def __init__(self, workers: int = 2, capacity: int = 512, processes: bool = False) -> None:
        self._pool: Executor
        if processes:
            # spawn: forking a process that runs server threads can copy held locks.
            ctx = multiprocessing.get_context("spawn")
            self._pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx)
        else:
            self._pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="trial")
        self._lock = threading.Lock()
        self._trials: OrderedDict[str, Future[SimulatedTrial]] = OrderedDict()
        self._capacity = capacity

    @staticmethod
    def key(spec: TrialSpec) -> str:
        return digest([spec.setting, spec.planner, spec.params, spec.seed, spec.memory])

    def trial(self, spec: TrialSpec) -> Future[SimulatedTrial]:
        """The (possibly running) simulation of a trial; started if it is not known yet."""
        key = self.key(spec)
        with self._lock:
            fut = self._trials.get(key)
            if fut is None or (fut.done() and fut.exception() is not None):
                fut = self._pool.submit(simulate_trial, spec)
                self._trials[key] = fut
                while len(self._trials) > self._capacity:
                    self._trials.popitem(last=False)
            else:
                self._trials.move_to_end(key)
            return fut

    def clip(self, spec: TrialSpec) -> Clip:
        return self.trial(spec).result()[0]

    def outcome(self, spec: TrialSpec, choice: str) -> Outcome:
        return self.trial(spec).result()[1][choice]

    def warm(self, spec: TrialSpec) -> None:
        """Start simulating a trial in the background."""
        self.trial(spec)

    def shutdown(self) -> None:
        self._pool.shutdown(wait=False, cancel_futures=True)
