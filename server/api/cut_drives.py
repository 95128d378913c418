"""Live drives a killed server left behind, stored incomplete by the next one to start.

A live drive is kept in memory until it ends (``server/api/realtime.py``); a server
killed during one leaves only its hold on the participant (``driving_until``), so the
participant could not drive again until the hold ran out, and the drive was never
stored. One server (its workers started together) serves a database, and a server
that is starting runs no drive yet: every hold it finds is a dead server's. Each such
drive is stored as incomplete from the state it started in, as if the page had left
at once, and the participant goes on with the next drive.
"""

from __future__ import annotations

from sqlalchemy.orm import Session, sessionmaker

from server.realtime import planning
from server.realtime.live import LiveTrial
from server.sim import scenarios
from server.store import inperson
from server.store.errors import StoreError


def store_cut_drives(factory: sessionmaker[Session], readers: sessionmaker[Session]) -> int:
    """Store every drive a dead server was running as incomplete; how many there were."""
    with readers() as session:
        tokens = inperson.held(session)
    for token in tokens:
        try:
            with readers() as session:
                p, setting, seed, spec, _ = inperson.next_drive(session, token)
        except StoreError:  # no drive at this step any more: only the hold is left
            inperson.let_go(factory, token)
            continue
        live = LiveTrial(scenarios.get(setting), seed, spec)
        if spec is None:
            inperson.record_practice(factory, token, p.step["run"], 0.0, False)
        else:
            index = p.step["index"]
            memory = planning.memory_after(spec, seed, live.states)  # the robot planned nothing yet
            inperson.record_drive(factory, token, index, spec, live.result(memory), [], 0, False)
    return len(tokens)
