"""What one participant, one socket or one server may take of the live drives.

Every drive shares the event loop that steps every other drive on time, so
these limits are what keeps a careless page or a hostile script from
stalling everyone's drive.
"""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Iterator
from datetime import timedelta

import pytest
from sqlalchemy import update
from websockets.exceptions import ConnectionClosedError

from server.clock import ManualClock
from server.realtime.limits import (
    DRIVE_BURST,
    DRIVE_RATE,
    IDLE_BURST,
    IDLE_RATE,
    MAX_MESSAGE_BYTES,
)
from server.sim import scenarios
from server.store.db import make_engine, session_factory, transaction
from server.store.inperson import HOLD_MARGIN_S
from server.store.models import Participant
from server.study.config import InPersonConfig
from tests.conftest import LiveServer
from tests.realtime_helpers import (
    make_study,
    participant,
    running,
    steps,
    stored_drives,
    until,
    until_command,
    ws,
)

HIGHWAY = scenarios.get("highway")


def _highway(url: str, name: str, drives: int = 1) -> None:
    make_study(url, name=name, settings=["highway"], trials_per_setting=drives,
               in_person=InPersonConfig(practice_points=None))  # fmt: skip


@pytest.fixture
def clocked(db_url: str) -> Iterator[tuple[LiveServer, ManualClock]]:
    clock = ManualClock()
    with LiveServer(db_url, clock=clock) as server:
        yield server, clock


def test_a_second_page_is_refused_while_the_first_keeps_its_drive(clocked):
    live, clock = clocked
    _highway(live.db_url, "twice")
    token = participant(live.url, "twice")
    with ws(live.url, token) as first, ws(live.url, token) as second:
        first.send(json.dumps({"type": "begin"}))
        until("start", first)
        drive = running(live, token)
        clock.settle()
        second.send(json.dumps({"type": "begin"}))
        refused = until("error", second)
        assert refused["status"] == 409 and "already running" in refused["detail"]
        first.send(json.dumps({"type": "control", "throttle": 1}))
        second.send(json.dumps({"type": "control", "brake": 1}))  # not its drive: ignored
        assert "begin" in until("error", second)["detail"]
        until_command(drive, 0.0, HIGHWAY.human.max_accel)
        steps(clock, HIGHWAY.dt, HIGHWAY.steps - 1, last=True)
        assert until("end", first)["state"]["status"] == "completed"
    ((trial, traj),) = stored_drives(live.db_url, token, 1)
    human = [u[1] for u in traj.controls]
    assert traj.complete and all(u == [0.0, HIGHWAY.human.max_accel] for u in human[1:])
    assert trial.outcome["complete"] is True


def test_a_server_at_its_limit_of_live_drives_refuses_another_with_503(db_url):
    clock = ManualClock()
    with LiveServer(db_url, clock=clock, max_live_drives=1) as live:
        _highway(live.db_url, "full")
        a, b = participant(live.url, "full"), participant(live.url, "full")
        with ws(live.url, a) as page_a, ws(live.url, b) as page_b:
            page_a.send(json.dumps({"type": "begin"}))
            until("start", page_a)
            running(live, a)
            clock.settle()
            page_b.send(json.dumps({"type": "begin"}))
            busy = until("error", page_b)
            assert busy["status"] == 503 and "as many live drives as it can (1)" in busy["detail"]
            steps(clock, HIGHWAY.dt, HIGHWAY.steps - 1, last=True)
            until("end", page_a)
            # Once a's drive is over, b's may start.
            page_b.send(json.dumps({"type": "begin"}))
            until("start", page_b)
            running(live, b)
            clock.settle()
            steps(clock, HIGHWAY.dt, HIGHWAY.steps - 1, last=True)
            until("end", page_b)
        assert [len(stored_drives(live.db_url, t, 1)) for t in (a, b)] == [1, 1]


def _answers(sock, n: int) -> list[str]:  # type: ignore[no-untyped-def]
    return [until("error", sock)["detail"] for _ in range(n)]


@pytest.mark.parametrize("db_url", ["sqlite"], indirect=True)
def test_a_flooding_socket_is_read_at_its_rate_not_as_fast_as_it_sends(clocked):
    live, clock = clocked
    _highway(live.db_url, "paced")
    token = participant(live.url, "paced")
    with ws(live.url, token) as sock:
        # Without a drive: the idle burst is answered, then nothing until the clock moves.
        for _ in range(int(IDLE_BURST) + 5):
            sock.send(json.dumps({"type": "hello"}))
        assert all("begin" in a for a in _answers(sock, int(IDLE_BURST)))
        with pytest.raises(TimeoutError):
            sock.recv(timeout=1.0)
        clock.advance(5 / IDLE_RATE)
        assert all("begin" in a for a in _answers(sock, 5))
        # While its drive runs, the socket may send more, but not without end.
        clock.advance(1 / IDLE_RATE)
        sock.send(json.dumps({"type": "begin"}))
        until("start", sock)
        running(live, token)
        clock.settle()
        for _ in range(int(DRIVE_BURST) + 10):
            sock.send(json.dumps({"type": "control", "steer": "left"}))
        assert all("steer" in a for a in _answers(sock, int(DRIVE_BURST)))
        with pytest.raises(TimeoutError):
            sock.recv(timeout=1.0)
        clock.advance(10 / DRIVE_RATE)  # less than a control period: no tick is due
        assert all("steer" in a for a in _answers(sock, 10))


@pytest.mark.parametrize("db_url", ["sqlite"], indirect=True)
def test_an_oversized_message_closes_only_its_own_socket(clocked):
    live, clock = clocked
    _highway(live.db_url, "big")
    token = participant(live.url, "big")
    with ws(live.url, token) as page, ws(live.url, "anyone") as other:
        page.send(json.dumps({"type": "begin"}))
        until("start", page)
        running(live, token)
        clock.settle()
        other.send(json.dumps({"type": "control", "junk": "x" * (MAX_MESSAGE_BYTES + 1)}))
        with pytest.raises(ConnectionClosedError) as closed:
            other.recv(timeout=30)
        assert closed.value.rcvd is not None and closed.value.rcvd.code == 1009
        steps(clock, HIGHWAY.dt, HIGHWAY.steps - 1, last=True)
        assert until("end", page)["state"]["status"] == "completed"


def _warm_up(live: LiveServer) -> None:
    """A few ticks of a first drive: the server's first plans build what later ones reuse."""
    token = participant(live.url, "crowd")
    with ws(live.url, token) as page:
        page.send(json.dumps({"type": "begin"}))
        until("start", page)
        for _ in range(5):
            until("tick", page)


def test_forty_sockets_on_one_link_leave_another_participants_drive_on_time(live):
    """Real time here: the server's own count of late ticks is the measure."""
    _highway(live.db_url, "crowd")
    _warm_up(live)
    victim, attacker = participant(live.url, "crowd"), participant(live.url, "crowd")
    ws_url = f"ws://{live.url.removeprefix('http://')}"
    # One argument with '=': a token may begin with '-', which argparse would take for an option.
    cmd = [sys.executable, "-m", "tests.ws_flood", "--url", ws_url, f"--token={attacker}"]
    with subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True) as flood:
        try:
            # Every socket is in, and flooding, before the victim's drive starts.
            first = json.loads(flood.stdout.readline())["first"]
            with ws(live.url, victim) as page:
                page.send(json.dumps({"type": "begin"}))
                until("start", page)
                for _ in range(50):  # five seconds of the drive under the flood
                    until("tick", page)
        finally:
            flood.stdin.close()
            flood.wait(timeout=60)
    # One of the forty got the attacker's drive; the rest were refused.
    assert sorted(first) == ["409"] * 39 + ["start"]
    # The victim left after 50 ticks: their drive is stored with the server's count of late
    # ticks (each started over 10 ms after its deadline; forty drives made 99 in 100 late).
    # A quiet machine gives 0-3 in 50; the bound leaves room for a machine busy with other
    # work (one running two other test suites gave 6; the whole suite in four processes on
    # two cores, with the lockstep trial batches of its other tests, gave 19) and still
    # fails the unlimited server, 99 in 100, by far.
    ((trial, traj),) = stored_drives(live.db_url, victim, 1)
    assert trial.index == 0 and not traj.complete and len(traj.tick_ms) >= 50
    assert traj.late_ticks <= 0.6 * len(traj.tick_ms), traj.late_ticks


def test_a_page_on_another_worker_is_refused_too_and_a_dead_workers_hold_runs_out(db_url):
    clock_a, clock_b = ManualClock(), ManualClock()
    with LiveServer(db_url, clock=clock_a) as a, LiveServer(db_url, clock=clock_b) as b:
        _highway(db_url, "workers", drives=2)
        token = participant(a.url, "workers")
        with ws(a.url, token) as first, ws(b.url, token) as second:
            first.send(json.dumps({"type": "begin"}))
            until("start", first)
            running(a, token)
            clock_a.settle()
            second.send(json.dumps({"type": "begin"}))  # the same participant, another worker
            refused = until("error", second)
            assert refused["status"] == 409 and "already running" in refused["detail"]
            steps(clock_a, HIGHWAY.dt, HIGHWAY.steps - 1, last=True)
            until("end", first)
        # A worker that died mid-drive leaves its hold: the next drive waits until it runs out.
        engine = make_engine(db_url)
        with transaction(session_factory(engine)) as s:
            held = clock_b.now() + timedelta(seconds=HIGHWAY.steps * HIGHWAY.dt + HOLD_MARGIN_S)
            s.execute(update(Participant).where(Participant.token == token)
                      .values(driving_until=held))  # fmt: skip
        engine.dispose()
        with ws(b.url, token) as page:
            page.send(json.dumps({"type": "begin"}))
            assert until("error", page)["status"] == 409
            clock_b.advance(HIGHWAY.steps * HIGHWAY.dt + HOLD_MARGIN_S + 1)
            page.send(json.dumps({"type": "begin"}))
            assert until("start", page)["index"] == 1
            running(b, token)
            clock_b.settle()
            steps(clock_b, HIGHWAY.dt, HIGHWAY.steps - 1, last=True)
            assert until("end", page)["state"]["status"] == "completed"
    assert [t.index for t, _ in stored_drives(db_url, token, 2)] == [0, 1]
