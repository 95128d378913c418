"""Simulate trials ahead of the participant: the clip and the outcome of each choice.

The seed and the planner memory fix everything, so while a participant
watches a clip the server can simulate both possible outcomes and only the
chosen one is committed. The cache is per process and only an accelerator:
any worker recomputes the same numbers on a miss.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from concurrent.futures import Future, ThreadPoolExecutor

from server.study.trial import CHOICES, Clip, Outcome, TrialSpec, digest, run_clip, run_outcome


class TrialCache:
    def __init__(self, workers: int = 2, capacity: int = 512) -> None:
        self._pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="trial")
        self._lock = threading.Lock()
        self._clips: OrderedDict[str, Future[Clip]] = OrderedDict()
        self._outcomes: OrderedDict[tuple[str, str], Future[Outcome]] = OrderedDict()
        self._capacity = capacity

    @staticmethod
    def key(spec: TrialSpec) -> str:
        return digest([spec.setting, spec.planner, spec.params, spec.seed, spec.memory])

    def _remember(self, table: OrderedDict, key, make):  # type: ignore[no-untyped-def]
        with self._lock:
            fut = table.get(key)
            if fut is None:
                fut = make()
                table[key] = fut
                while len(table) > self._capacity:
                    table.popitem(last=False)
            else:
                table.move_to_end(key)
            return fut

    def clip(self, spec: TrialSpec) -> Future[Clip]:
        return self._remember(
            self._clips, self.key(spec), lambda: self._pool.submit(run_clip, spec)
        )

    def outcome(self, spec: TrialSpec, choice: str) -> Future[Outcome]:
        clip = self.clip(spec)
        return self._remember(
            self._outcomes,
            (self.key(spec), choice),
            lambda: self._pool.submit(lambda: run_outcome(spec, clip.result(), choice)),
        )

    def warm(self, spec: TrialSpec) -> None:
        """Start simulating the clip and both outcomes of a trial in the background."""
        for choice in CHOICES:
            self.outcome(spec, choice)

    def shutdown(self) -> None:
        self._pool.shutdown(wait=False, cancel_futures=True)
