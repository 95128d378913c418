"""The live drives' robots, planned outside the interpreter of the event loop.

A drive's robot is the closed loop's robot (``planners.policy.Replanning``,
a fresh plan every control step). In a server its plans run in processes of
their own, spawned like the online trials' simulation pool, so the event
loop that steps every drive and serves every socket never waits for numpy
under its interpreter lock. A drive keeps its robot in one process for its
whole length (planner, memory and generator stay there; only a state goes
in and a control comes out each step), and the loop asks for the next
control as soon as a step is taken, so it is ready at the next deadline.

That request runs ahead of the drive by one step: a drive that ends early
(the page left) has had one plan more than it took, and the robot's memory
after the drive is the one before that plan, as a replay of the stored
steps computes it. If a planning process dies, the drive's robot is computed
again from the stored states in another one (its controls are a function of
them), so the drive can be stored as it happened.
"""

from __future__ import annotations

import asyncio
import multiprocessing
import os
import secrets
from concurrent.futures import BrokenExecutor, Executor, ProcessPoolExecutor, ThreadPoolExecutor
from typing import Any

import numpy as np

from server import planners
from server.planners.policy import Replanning
from server.sim import allocator, scenarios
from server.study.trial import TrialSpec

PROCESSES = 2  # per server process: a plan takes a few ms, so two keep 25 drives on time


class _Robot:
    """One drive's robot, inside a planning process."""

    def __init__(self, spec: TrialSpec, seed: int) -> None:
        self.planner = spec.planner_for(scenarios.get(spec.setting))
        memory = self.planner.begin_interaction(spec.memory)
        rng = planners.restore_rng(memory, seed)
        # A fresh plan every control step: a person's input can change at any tick.
        self.policy = Replanning(self.planner, [memory], [rng], stride=1)
        self.before = self.policy.memories
        self.plans = 0

    def act(self, state: np.ndarray, t: int) -> np.ndarray:
        self.before = self.policy.memories  # act replaces the list; it never changes it
        u, _ = self.policy.act(np.asarray(state, dtype=float)[None], t)
        self.plans += 1
        return u[0].copy()

    def end(self, states: Any) -> dict[str, Any]:
        """The memory after the drive of ``states`` (one more than the steps taken)."""
        taken = len(states) - 1
        if self.plans not in (taken, taken + 1):
            raise ValueError(f"{self.plans} plans for a drive of {taken} steps")
        memories = self.policy.memories if self.plans == taken else self.before
        return self.planner.end_interaction(memories[0], np.asarray(states, dtype=float))


_ROBOTS: dict[str, _Robot] = {}  # in each planning process (or thread): its drives' robots


def _open(key: str, spec: TrialSpec, seed: int) -> None:
    _ROBOTS[key] = _Robot(spec, seed)


def _act(key: str, state: np.ndarray, t: int) -> np.ndarray:
    return _ROBOTS[key].act(state, t)


def _end(key: str, states: Any) -> dict[str, Any]:
    return _ROBOTS.pop(key).end(states)


def _drop(key: str) -> None:
    _ROBOTS.pop(key, None)


def _again(spec: TrialSpec, seed: int, states: Any) -> dict[str, Any]:
    """The memory after a drive whose robot was lost: its plans again, from the states."""
    robot = _Robot(spec, seed)
    for k in range(len(states) - 1):
        robot.act(np.asarray(states[k]), k)
    return robot.end(states)


def process_id() -> int:
    return os.getpid()


class Planning:
    """The planning processes of one server process (threads with ``processes=False``)."""

    def __init__(self, processes: bool = False, size: int = PROCESSES) -> None:
        self._processes = processes
        self._executors = [self._new() for _ in range(size)]
        self._drives = [0] * size

    def _new(self) -> Executor:
        if self._processes:
            # spawn: forking a process that runs server threads can copy held locks.
            ctx = multiprocessing.get_context("spawn")
            return ProcessPoolExecutor(1, mp_context=ctx, initializer=allocator.tune)
        return ThreadPoolExecutor(1, thread_name_prefix="plan")

    def warm(self) -> None:
        """Start every planning process now, so the first drive does not wait for one."""
        for executor in self._executors:
            executor.submit(process_id)

    def process_ids(self) -> list[int]:
        return [e.submit(process_id).result() for e in self._executors]

    async def robot(self, spec: TrialSpec, seed: int) -> LiveRobot:
        """A drive's robot, in the process with the fewest drives."""
        slot = min(range(len(self._executors)), key=self._drives.__getitem__)
        robot = LiveRobot(self, slot, spec, seed)
        self._drives[slot] += 1
        try:
            await robot.call(_open, robot.key, spec, seed)
        except BaseException:
            self._drives[slot] -= 1
            raise
        return robot

    def executor(self, slot: int) -> Executor:
        return self._executors[slot]

    def replace(self, slot: int, broken: Executor) -> None:
        """A new process in place of one that died (once, however many drives noticed)."""
        if self._executors[slot] is broken:
            self._executors[slot] = self._new()
            broken.shutdown(wait=False, cancel_futures=True)

    def release(self, slot: int) -> None:
        self._drives[slot] -= 1

    def shutdown(self) -> None:
        for executor in self._executors:
            executor.shutdown(wait=False, cancel_futures=True)


class LiveRobot:
    """A drive's robot as the event loop sees it: controls to await, then its memory after."""

    def __init__(self, pool: Planning, slot: int, spec: TrialSpec, seed: int) -> None:
        self.pool, self.slot, self.spec, self.seed = pool, slot, spec, seed
        self.key = secrets.token_hex(8)
        self.executor = pool.executor(slot)
        self.lost = False  # its process died: the rest is computed again elsewhere
        self._held = True  # counted among its process's drives

    def _release(self) -> None:
        if self._held:
            self._held = False
            self.pool.release(self.slot)

    async def call(self, fn: Any, *args: Any) -> Any:
        try:
            return await asyncio.wrap_future(self.executor.submit(fn, *args))
        except BrokenExecutor:
            self.lost = True
            self.pool.replace(self.slot, self.executor)
            raise

    def plan(self, state: np.ndarray, t: int) -> asyncio.Task[np.ndarray]:
        """The control at ``state`` (step ``t``), planning from now on."""
        return asyncio.ensure_future(self.call(_act, self.key, np.array(state), t))

    async def end(self, states: list[Any]) -> dict[str, Any]:
        """The robot's memory after the drive of ``states``; the robot is gone afterwards."""
        try:
            if not self.lost:
                try:
                    return await self.call(_end, self.key, states)
                except BrokenExecutor:
                    pass
            executor = self.pool.executor(self.slot)
            return await asyncio.wrap_future(executor.submit(_again, self.spec, self.seed, states))
        finally:
            self._release()

    async def drop(self) -> None:
        """Forget the robot without its memory (the drive was not stored)."""
        try:
            if not self.lost:
                await self.call(_drop, self.key)
        except BrokenExecutor:
            pass
        finally:
            self._release()
