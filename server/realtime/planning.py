"""The live drives' robots, planned outside the interpreter of the event loop.

A drive's robot is the closed loop's robot (``planners.policy.Replanning``,
a fresh plan every control step). In a server its plans run in processes of
their own, spawned like the online trials' simulation pool, so the event
loop that steps every drive and serves every socket never waits for numpy
under its interpreter lock. A drive keeps its robot in one process for its
whole length (planner, memory and generator stay there; only a state goes
in and a control comes out each step), and the loop asks for the next
control as soon as a step is taken, so it is ready at the next deadline.
The plans of robots alike that are waiting in one process together are made
in one planner call: most of a plan's cost is the call (on this machine five
highway plans took 1.4 times as long in one call as one plan alone).

That request runs ahead of the drive by one step: a drive that ends early
(the page left) has had one plan more than it took, and the robot's memory
after the drive is the one before that plan, as a replay of the stored
steps computes it. If a planning process dies, the drive's robot is computed
again from the stored states in another one (its controls are a function of
them), so the drive can be stored as it happened.
"""

from __future__ import annotations

import asyncio
import collections
import json
import multiprocessing
import secrets
from concurrent.futures import BrokenExecutor, ThreadPoolExecutor
from multiprocessing.connection import Connection
from typing import Any

import numpy as np

from server import planners
from server.planners.policy import Replanning, act_together
from server.sim import allocator, scenarios
from server.study.trial import TrialSpec

# 25 drives replanning ten times a second, at 2-4 ms a plan, need half a core to a whole
# one. The app gives each worker one process per core over the workers' count; this is
# the default of one worker on a two-core machine.
PROCESSES = 2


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
        # Robots alike may plan in one call: the same planner, scenario and parameters.
        self.alike = (spec.setting, spec.planner, json.dumps(spec.params, sort_keys=True))

    def act(self, state: np.ndarray, t: int) -> np.ndarray:
        self.before = self.policy.memories  # act replaces the list; it never changes it
        u, _ = self.policy.act(np.asarray(state, dtype=float)[None], t)
        self.plans += 1
        return u[0].copy()

    @staticmethod
    def act_together(robots: list[_Robot], states: list[np.ndarray]) -> list[np.ndarray]:
        for robot in robots:
            robot.before = robot.policy.memories
            robot.plans += 1
        u = act_together([r.policy for r in robots], np.asarray(states, dtype=float))
        return [row.copy() for row in u]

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


def memory_after(spec: TrialSpec, seed: int, states: Any) -> dict[str, Any]:
    """The memory after a drive whose robot was lost: its plans again, from the states."""
    robot = _Robot(spec, seed)
    for k in range(len(states) - 1):
        robot.act(np.asarray(states[k]), k)
    return robot.end(states)


def _serve(conn: Connection) -> None:
    """A planning process: calls in, replies out in their order, until the server goes."""
    allocator.tune()
    while True:
        try:
            calls = [conn.recv()]
            while conn.poll():  # every call waiting now is answered in one go
                calls.append(conn.recv())
        except (EOFError, OSError):
            return
        for reply in _answer(calls):
            conn.send(reply)


def _answer(calls: list[tuple[Any, tuple[Any, ...]]]) -> list[tuple[bool, Any]]:
    """The replies to ``calls``, in order. The plans of robots alike that wait together
    are made in one planner call: what a plan costs is mostly the call, and a batch plans
    each world exactly as it would alone (``policy.act_together``)."""
    replies: list[tuple[bool, Any]] = [(False, None)] * len(calls)
    waiting: dict[tuple[str, str, str], list[int]] = {}

    def plan_waiting() -> None:
        for group in waiting.values():
            robots = [_ROBOTS[calls[i][1][0]] for i in group]
            try:
                us = _Robot.act_together(robots, [calls[i][1][1] for i in group])
                for i, u in zip(group, us, strict=True):
                    replies[i] = (True, u)
            except Exception as exc:
                for i in group:
                    replies[i] = (False, exc)
        waiting.clear()

    for i, (fn, args) in enumerate(calls):
        robot = _ROBOTS.get(args[0]) if fn is _act else None
        if robot is not None and all(
            calls[j][1][0] != args[0] for g in waiting.values() for j in g
        ):
            waiting.setdefault(robot.alike, []).append(i)
            continue
        plan_waiting()  # anything else sees the robots as the calls before it left them
        try:
            replies[i] = (True, fn(*args))
        except Exception as exc:  # the caller's to raise
            replies[i] = (False, exc)
    plan_waiting()
    return replies


class _Process:
    """One planning process, spoken to over a pipe that the event loop reads itself.

    No thread of the server's takes part (an executor's would each need the interpreter
    lock the event loop holds), and the replies come back in the order of the calls.
    """

    def __init__(self) -> None:
        # spawn: forking a process that runs server threads can copy held locks.
        ctx = multiprocessing.get_context("spawn")
        self.conn, child = ctx.Pipe()
        self.process = ctx.Process(target=_serve, args=(child,), daemon=True)
        self.process.start()
        child.close()
        self.pending: collections.deque[asyncio.Future[Any]] = collections.deque()
        self.loop: asyncio.AbstractEventLoop | None = None
        self.broken = False

    def submit(self, fn: Any, *args: Any) -> asyncio.Future[Any]:
        loop = asyncio.get_running_loop()
        fut: asyncio.Future[Any] = loop.create_future()
        if not self.broken and self.loop is None:
            self.loop = loop
            loop.add_reader(self.conn.fileno(), self._readable)
        try:
            if self.broken:
                raise BrokenExecutor("the planning process has died")
            self.conn.send((fn, args))  # a few hundred bytes: the pipe takes them at once
        except (OSError, ValueError, BrokenExecutor):
            self._break()
            fut.set_exception(BrokenExecutor("the planning process has died"))
            return fut
        self.pending.append(fut)
        return fut

    def _readable(self) -> None:
        try:
            while self.conn.poll():
                ok, value = self.conn.recv()
                fut = self.pending.popleft()
                if fut.done():  # its caller stopped waiting
                    continue
                if ok:
                    fut.set_result(value)
                else:
                    fut.set_exception(value)
        except (EOFError, OSError):
            self._break()

    def _break(self) -> None:
        if self.loop is not None:
            self.loop.remove_reader(self.conn.fileno())
            self.loop = None
        self.broken = True
        while self.pending:
            fut = self.pending.popleft()
            if not fut.done():
                fut.set_exception(BrokenExecutor("the planning process has died"))

    def shutdown(self) -> None:
        if self.loop is not None and not self.loop.is_closed():
            self.loop.remove_reader(self.conn.fileno())
        self.conn.close()
        self.process.terminate()
        self.process.join(timeout=5)


class _Thread:
    """The same calls on a thread of this process (tests' servers, which plan in threads)."""

    def __init__(self) -> None:
        self.executor = ThreadPoolExecutor(1, thread_name_prefix="plan")
        self.broken = False

    def submit(self, fn: Any, *args: Any) -> asyncio.Future[Any]:
        return asyncio.wrap_future(self.executor.submit(fn, *args))

    def shutdown(self) -> None:
        self.executor.shutdown(wait=False, cancel_futures=True)


class Planning:
    """The planning processes of one server process (threads with ``processes=False``)."""

    def __init__(self, processes: bool = False, size: int = PROCESSES) -> None:
        self._processes = processes
        self._slots: list[_Process | _Thread | None] = [None] * size
        self._drives = [0] * size

    def _slot(self, i: int) -> _Process | _Thread:
        slot = self._slots[i]
        if slot is None or slot.broken:
            if slot is not None:
                slot.shutdown()
            slot = self._slots[i] = _Process() if self._processes else _Thread()
        return slot

    def warm(self) -> None:
        """Start every planning process now, so the first drive does not wait for one."""
        for i in range(len(self._slots)):
            self._slot(i)

    async def robot(self, spec: TrialSpec, seed: int) -> LiveRobot:
        """A drive's robot, in the process with the fewest drives."""
        i = min(range(len(self._slots)), key=self._drives.__getitem__)
        robot = LiveRobot(self, i, spec, seed)
        self._drives[i] += 1
        try:
            await robot.call(_open, robot.key, spec, seed)
        except BaseException:
            self._drives[i] -= 1
            raise
        return robot

    def slot(self, i: int) -> _Process | _Thread:
        return self._slot(i)

    def release(self, i: int) -> None:
        self._drives[i] -= 1

    def shutdown(self) -> None:
        for slot in self._slots:
            if slot is not None:
                slot.shutdown()


class LiveRobot:
    """A drive's robot as the event loop sees it: controls to await, then its memory after."""

    def __init__(self, pool: Planning, slot: int, spec: TrialSpec, seed: int) -> None:
        self.pool, self.index, self.spec, self.seed = pool, slot, spec, seed
        self.key = secrets.token_hex(8)
        self.slot = pool.slot(slot)
        self.lost = False  # its process died: the rest is computed again elsewhere
        self._held = True  # counted among its process's drives

    def _release(self) -> None:
        if self._held:
            self._held = False
            self.pool.release(self.index)

    async def call(self, fn: Any, *args: Any) -> Any:
        try:
            return await self.slot.submit(fn, *args)
        except BrokenExecutor:
            self.lost = True
            raise

    def plan(self, state: np.ndarray, t: int) -> asyncio.Future[np.ndarray]:
        """The control at ``state`` (step ``t``), planning from now on."""
        return asyncio.ensure_future(self.call(_act, self.key, np.array(state), t))

    async def end(self, states: Any) -> dict[str, Any]:
        """The robot's memory after the drive of ``states``; the robot is gone afterwards."""
        try:
            if not self.lost:
                try:
                    return await self.call(_end, self.key, states)
                except BrokenExecutor:
                    pass
            # Its process died: a new one (the pool replaces it) plans the drive again.
            return await self.pool.slot(self.index).submit(
                memory_after, self.spec, self.seed, states
            )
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
