"""Several server processes on one database, on SQLite and PostgreSQL: each registers and
beats, and a sweep cuts only the live drives of a process that stopped beating, never
its own, never a drive a live process took since, and stores each cut drive once."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import pytest
from pydantic import ValidationError
from sqlalchemy import select

from server.api.cut_drives import store_cut_drives
from server.clock import ManualClock
from server.settings import Settings
from server.store import inperson, instances
from server.store.db import make_engine, reader_factory, session_factory, transaction
from server.store.models import Participant, ServerInstance, Trial
from server.study.steps import DriveStep
from tests.conftest import LiveServer
from tests.realtime_helpers import make_study, participant

DEAD_S = 30.0
DRIVE_S = 10.0


@pytest.fixture
def drivers(db_url):  # type: ignore[no-untyped-def]
    """Three participants at their first drive, and the store's factories on a manual clock
    (no server running: each test plays the processes itself)."""
    with LiveServer(db_url) as live:
        make_study(db_url, name="hb", settings=["highway"], trials_per_setting=2,
                   in_person={"practice_points": None})  # fmt: skip
        tokens = [participant(live.url, "hb") for _ in range(3)]
    clock = ManualClock()
    engine = make_engine(db_url)
    yield tokens, clock, session_factory(engine, clock), reader_factory(engine)
    engine.dispose()


def _row(readers, token):  # type: ignore[no-untyped-def]
    with readers() as s:
        return s.scalar(select(Participant).where(Participant.token == token))


def _drives(readers, token) -> list[tuple[int, bool]]:  # type: ignore[no-untyped-def]
    with readers() as s:
        rows = s.execute(
            select(Trial.index, Trial.outcome)
            .join(Participant, Participant.id == Trial.participant_id)
            .where(Participant.token == token)
        ).all()
    return [(i, bool(outcome["complete"])) for i, outcome in rows]


def test_a_live_processs_drives_are_never_cut_and_a_dead_ones_are_cut_once_it_stops_beating(
    drivers,
):
    (mine, theirs, other), clock, factory, readers = drivers
    a, b = instances.register(factory), instances.register(factory)
    assert inperson.hold(factory, mine, DRIVE_S, a) is not None
    assert inperson.hold(factory, theirs, DRIVE_S, b) is not None
    # Both beat within the window: neither's drive is anyone's to cut.
    clock.advance(DEAD_S - 1)
    instances.beat(factory, a)
    instances.beat(factory, b)
    assert store_cut_drives(factory, readers, a, DEAD_S) == 0
    assert store_cut_drives(factory, readers, None, DEAD_S) == 0  # a server starting up
    # b stops beating; a goes on. Until b has been silent for DEAD_S, its drive stays.
    clock.advance(DEAD_S - 1)
    instances.beat(factory, a)
    assert store_cut_drives(factory, readers, a, DEAD_S) == 0
    clock.advance(2)
    instances.beat(factory, a)
    assert store_cut_drives(factory, readers, a, DEAD_S) == 1
    assert _drives(readers, theirs) == [(0, False)]
    cut = _row(readers, theirs)
    assert cut.step == DriveStep(index=1)
    assert cut.driving_until is None and cut.driving_on is None
    # a's drive runs on, and the participant with no drive was never touched.
    kept = _row(readers, mine)
    assert kept.driving_on == a and kept.step == DriveStep(index=0)
    assert _drives(readers, mine) == [] and _drives(readers, other) == []
    # A process sweeping never cuts its own drives, however late its own beat looks.
    clock.advance(10 * DEAD_S)
    assert store_cut_drives(factory, readers, a, DEAD_S) == 0
    assert _row(readers, mine).driving_on == a
    # The dead process's row is forgotten once it holds nothing; the live one's is kept.
    instances.beat(factory, a)
    assert instances.forget_dead(factory, DEAD_S) == 1
    with readers() as s:
        assert list(s.scalars(select(ServerInstance.id))) == [a]


def test_a_hold_a_live_process_took_after_a_dead_ones_ran_out_is_left_alone(drivers):
    (token, _, _), clock, factory, readers = drivers
    dead, live = instances.register(factory), instances.register(factory)
    assert inperson.hold(factory, token, DRIVE_S, dead) is not None
    clock.advance(DEAD_S + 1)
    instances.beat(factory, live)
    with readers() as s:  # a sweeper's snapshot, taken before the page came back
        [(found, on, step)] = instances.orphaned(s, clock.now(), live, DEAD_S)
    assert (found, on, step) == (token, dead, DriveStep(index=0))
    clock.advance(DRIVE_S + inperson.HOLD_MARGIN_S)  # the dead process's hold ran out
    instances.beat(factory, live)
    assert inperson.hold(factory, token, DRIVE_S, live) is not None  # the page drives again
    assert not instances.take_over(factory, token, on, "sweeper", DEAD_S)
    assert _row(readers, token).driving_on == live and _drives(readers, token) == []
    # And a late let-go by the dead process's code frees nothing of the live drive.
    inperson.let_go(factory, token, dead)
    assert _row(readers, token).driving_on == live


def test_two_processes_sweeping_the_same_dead_drive_store_it_once(drivers):
    (token, _, _), clock, factory, readers = drivers
    dead = instances.register(factory)
    sweepers = [instances.register(factory) for _ in range(4)]
    assert inperson.hold(factory, token, DRIVE_S, dead) is not None
    clock.advance(DEAD_S + 1)
    for s in sweepers:
        instances.beat(factory, s)
    with ThreadPoolExecutor(len(sweepers)) as pool:
        cuts = list(pool.map(lambda s: store_cut_drives(factory, readers, s, DEAD_S), sweepers))
    assert sum(cuts) == 1
    assert _drives(readers, token) == [(0, False)]
    p = _row(readers, token)
    assert p.step == DriveStep(index=1) and p.driving_on is None


def test_a_hold_taken_before_the_heartbeats_existed_is_cut_at_start_up(drivers):
    (token, _, _), _, factory, readers = drivers
    assert inperson.hold(factory, token, DRIVE_S, "gone") is not None
    with transaction(factory) as s:  # as migration 0010 leaves an older server's hold
        s.get(Participant, _row(readers, token).id).driving_on = None
    assert store_cut_drives(factory, readers, None, DEAD_S) == 1
    assert _drives(readers, token) == [(0, False)]


def test_a_heartbeat_setting_that_would_make_a_live_server_dead_is_refused():
    with pytest.raises(ValidationError, match="at least two heartbeats"):
        Settings(beat_s=5, dead_after_s=6)
    assert Settings(beat_s=0.5, dead_after_s=2).dead_after_s == 2
