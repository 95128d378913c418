"""Live drives a dead server process left behind, stored incomplete by a live one.

A live drive is kept in the memory of the worker process running it until it ends
(``server/api/realtime.py``); a process killed during one leaves only its hold on the
participant (``driving_until``, and ``driving_on`` naming the process), so the
participant could not drive again until the hold ran out, and the drive was never
stored. Several servers may serve one database, so a hold is cut only once the process
it names has stopped beating (``server.store.instances``): at start-up, and on every
heartbeat of every live process. Each such drive is stored as incomplete from the
state it started in, as if the page had left at once, and the participant goes on with
the next drive.
"""

from __future__ import annotations

from sqlalchemy.orm import Session, sessionmaker

from server.realtime import planning
from server.realtime.live import LiveTrial
from server.sim import scenarios
from server.store import inperson, instances
from server.store.db import clock_of_factory
from server.store.errors import Conflict, StoreError
from server.study.steps import DriveStep, PracticeStep

SWEEPER = "start-up"  # the hold's process while a server that is starting cuts it


def store_cut_drives(
    factory: sessionmaker[Session],
    readers: sessionmaker[Session],
    own: str | None = None,
    dead_after_s: float = instances.DEAD_AFTER_S,
) -> int:
    """Store every drive a dead server process was running as incomplete; how many there
    were. ``own``: the sweeping process, whose drives are never cut."""
    now = clock_of_factory(factory).now()
    with readers() as session:
        holds = instances.orphaned(session, now, own, dead_after_s)
    cut = 0
    for token, dead, step in holds:
        by = own or SWEEPER
        # Ours for as long as storing it could take; a hold taken since by a live process
        # (this one ran out, and the page started the drive anew) is left alone.
        if not instances.take_over(factory, token, dead, by, dead_after_s):
            continue
        try:
            with readers() as session:
                p, setting, seed, spec, _ = inperson.next_drive(session, token)
            if p.step != step:  # another sweeper stored it meanwhile
                raise Conflict("the drive was stored meanwhile")
            live = LiveTrial(scenarios.get(setting), seed, spec)
            if isinstance(step, PracticeStep):
                inperson.record_practice(factory, token, step.run, 0.0, False)
            elif isinstance(step, DriveStep) and spec is not None:
                memory = planning.memory_after(spec, seed, live.states)  # nothing planned yet
                result = live.result(memory)
                inperson.record_drive(factory, token, step.index, spec, result, [], 0, False)
        except StoreError:  # no drive at that step any more: only the hold is left
            inperson.let_go(factory, token, by)
            continue
        cut += 1
    return cut
