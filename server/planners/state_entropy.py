"""State Entropy (eq. 3): reward + lambda * log(distance to the nearest past trajectory).

The buffer holds the joint positions ``(T + 1, 2, 2)`` of the last
``buffer_size`` interactions. A candidate's trajectory over the planning
horizon is compared with each buffered trajectory over the same stretch of
its interaction (the same time since the start), with the Euclidean norm over
all steps and both agents; the particle estimate of the entropy is the log
of the smallest such distance.
"""

from __future__ import annotations

from collections import OrderedDict
from typing import Any

import numpy as np

from server.planners.stackelberg import Memory, Pairs, StackelbergPlanner


class StateEntropyPlanner(StackelbergPlanner):
    name = "state-entropy"

    _CACHED_BUFFERS = 64  # interactions' buffers held as arrays (a few worlds each)

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        # A buffer is plain data in memory (lists); converting it at every plan costs
        # more than the planning, so each buffer list seen is converted once.
        self._arrays: OrderedDict[int, tuple[list[Any], np.ndarray]] = OrderedDict()

    def _past(self, buffer: list[Any]) -> np.ndarray:
        """The buffer ``(N, T + 1, 2, 2)`` as an array, converted once per list object."""
        hit = self._arrays.get(id(buffer))
        if hit is not None and hit[0] is buffer:
            self._arrays.move_to_end(id(buffer))
            return hit[1]
        past = np.asarray(buffer, dtype=float)
        self._arrays[id(buffer)] = (buffer, past)  # holding the list keeps its id unique
        if len(self._arrays) > self._CACHED_BUFFERS:
            self._arrays.popitem(last=False)
        return past

    def initial_memory(self) -> Memory:
        return {**super().initial_memory(), "buffer": []}

    def end_interaction(self, memory: Memory, states: np.ndarray) -> Memory:
        mem = super().end_interaction(memory, states)
        positions = np.asarray(states, dtype=float)[:, :, :2]
        buffer = [*memory.get("buffer", []), positions.tolist()]
        mem["buffer"] = buffer[-self.config.buffer_size :]
        return mem

    def buffer_windows(self, memory: Memory) -> np.ndarray | None:
        """(N, H + 1, 2, 2) buffered positions over the stretch the current plan covers."""
        buffer = memory.get("buffer") or []
        if not buffer:
            return None
        past = self._past(buffer)  # (N, T + 1, 2, 2)
        t = int(memory.get("step", 0))
        idx = np.minimum(t + self.stride * np.arange(self.config.horizon + 1), past.shape[1] - 1)
        return past[:, idx]

    def novelty(self, robot: np.ndarray, human: np.ndarray, memory: Memory) -> np.ndarray | None:
        """(K, M) distance of each pair's joint trajectory to the nearest buffered one.

        ``robot`` is one world's ``(K, H + 1, 4)``, ``human`` its ``(M, H + 1, 4)``.
        """
        windows = self.buffer_windows(memory)
        if windows is None:
            return None
        r = robot[:, None, :, :2] - windows[None, :, :, 0]  # (K, N, H + 1, 2)
        h = human[:, None, :, :2] - windows[None, :, :, 1]  # (M, N, H + 1, 2)
        d2 = (r * r).sum(axis=(-1, -2))[:, None, :] + (h * h).sum(axis=(-1, -2))[None, :, :]
        return np.sqrt(d2.min(axis=-1))

    def robot_bonus(self, pairs: Pairs, memories: list[Memory], context: Any) -> np.ndarray | float:
        if self.config.state_lambda == 0 or not any(m.get("buffer") for m in memories):
            return 0.0
        ro = pairs.rollout
        out = np.zeros(ro.robot_return.shape)
        # Each world's buffer has its own length: a few worlds a call, one novelty each.
        for w, memory in enumerate(memories):
            dist = self.novelty(ro.robot_states[w], ro.human_states[w], memory)
            if dist is not None:
                out[w] = self.config.state_lambda * np.log(dist + self.config.state_eps)
        return out
