"""Shared fixtures: throw-away databases (SQLite file, PostgreSQL) and a real HTTP server."""

from __future__ import annotations

import contextlib
import os
import re
import shutil
import threading
import time
import uuid
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import httpx
import psycopg
import pytest
import uvicorn
from playwright.sync_api import Browser, BrowserContext, Page, sync_playwright

from server.api.app import create_app
from server.api.limits import UVICORN
from server.bots import free_port
from server.clock import ManualClock
from server.store.auth import create_experimenter
from server.store.db import make_engine, session_factory, transaction
from tests.pg_server import PG

# The machine's PostgreSQL, or one the tests start when it does not answer (tests/pg_server.py).


def __getattr__(name: str) -> str:
    # PG_ADMIN, the admin URL of the server in use, is known once it was found (or started).
    if name == "PG_ADMIN":
        return PG.admin_url
    raise AttributeError(name)


# The longest tests (seconds each on a 2-core machine, `pytest --durations`), run first:
# under pytest-xdist (`make test`) the workers then end together instead of one of them
# starting a minute-long test while the others sit idle. Order only; nothing is skipped.
LONGEST_FIRST = (
    "tests/test_balance.py::test_conditions_and_latin_rows_balance_among_completers",
    "tests/test_balance.py::test_within_subject_robot_and_setting_orders_balance",
    "tests/test_analysis_report.py",
    "tests/test_crash.py",
    "tests/test_two_hosts.py",
    "tests/test_web_participant.py::test_a_participant_completes_the_whole_demo_clicking",
    "tests/test_study_api.py::test_concurrent_qualifiers_are_balanced_across_conditions",
    "tests/test_shared_trials.py",
    "tests/test_study_api.py::test_a_participant_completes_all_36_trials_of_the_demo",
    "tests/test_reproduce.py",
    "tests/test_calibration.py::test_a_study_filled_by_bots",
    "tests/test_calibration.py::test_calibration_recovers_known_parameters",
    "tests/test_realtime_workers.py",
    "tests/test_simulate.py",
    "tests/test_fuzz.py",
    "tests/test_bots.py",
)


def pytest_configure(config: pytest.Config) -> None:
    # The suite runs at the simulation processes' own priority. A server we spawn puts its
    # simulations under SCHED_IDLE (precompute._start_pool_process), so a test process at
    # normal priority that kept both cores busy starved them: beside two such loops
    # `reproduce --quick` had not finished after 140 s (31 s alone), and CI's servers
    # timed out stopping and driving. At one priority every process (each xdist worker,
    # each server it spawns, its simulations, Chromium) shares the cores fairly: 54 s
    # beside the same two loops. Set here, before xdist's workers start, they inherit it.
    if hasattr(os, "SCHED_IDLE"):
        with contextlib.suppress(OSError):
            os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    def rank(item: pytest.Item) -> int:
        for i, prefix in enumerate(LONGEST_FIRST):
            if item.nodeid.startswith(prefix):
                return i
        return len(LONGEST_FIRST)

    items.sort(key=rank)  # stable: the rest keep pytest's order


@pytest.fixture(scope="session", autouse=True)
def _own_postgresql_stopped() -> Iterator[None]:
    """A cluster the tests started is stopped and removed when they end."""
    yield
    PG.close()


@contextmanager
def _throwaway_postgresql() -> Iterator[str]:
    """A fresh PostgreSQL database on the server in use, dropped afterwards."""
    name = f"influence_test_{uuid.uuid4().hex[:12]}"
    with psycopg.connect(PG.admin_url, autocommit=True) as conn:
        conn.execute(f'CREATE DATABASE "{name}"')
    try:
        yield PG.database_url(name)
    finally:
        with psycopg.connect(PG.admin_url, autocommit=True) as conn:
            conn.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')


@pytest.fixture(params=["sqlite", "postgresql"])
def db_url(request: pytest.FixtureRequest, tmp_path) -> Iterator[str]:
    """A fresh, empty database of each kind; PostgreSQL's is dropped afterwards."""
    if request.param == "sqlite":
        yield f"sqlite:///{tmp_path / 'study.db'}"
        return
    with _throwaway_postgresql() as url:
        yield url


class LiveServer:
    """uvicorn serving the app in a background thread, on a free loopback port."""

    def __init__(self, db_url: str, **app_options: Any) -> None:
        self.db_url = db_url
        self.port = free_port()
        self.app = create_app(db_url, **app_options)
        config = uvicorn.Config(
            self.app, host="127.0.0.1", port=self.port, log_level="warning", **UVICORN
        )
        self.server = uvicorn.Server(config)
        self.thread = threading.Thread(target=self.server.run, daemon=True)

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def __enter__(self) -> LiveServer:
        self.thread.start()
        deadline = time.monotonic() + 30
        while not self.server.started:
            if time.monotonic() > deadline or not self.thread.is_alive():
                raise RuntimeError("the test server did not start")
            time.sleep(0.02)
        return self

    def __exit__(self, *exc: object) -> None:
        self.server.should_exit = True
        self.thread.join(timeout=30)


@pytest.fixture
def live(db_url: str) -> Iterator[LiveServer]:
    with LiveServer(db_url) as server:
        yield server


@pytest.fixture
def clocked(db_url: str) -> Iterator[tuple[LiveServer, ManualClock]]:
    """A live server whose clock moves only when the test says, on each database."""
    clock = ManualClock()
    with LiveServer(db_url, clock=clock) as server:
        yield server, clock


@pytest.fixture
def http(live: LiveServer) -> Iterator[httpx.Client]:
    with httpx.Client(base_url=live.url, timeout=60) as client:
        yield client


ADMIN_PASSWORD = "correct horse battery"


@pytest.fixture
def admin(http: httpx.Client, live: LiveServer) -> httpx.Client:
    """``http`` signed in as ``ada``, an admin experimenter of the live server's database."""
    engine = make_engine(live.db_url)
    with transaction(session_factory(engine)) as s:
        create_experimenter(s, "ada", ADMIN_PASSWORD, admin=True)
    engine.dispose()
    r = http.post("/api/admin/token", json={"username": "ada", "password": ADMIN_PASSWORD})
    http.headers["authorization"] = f"Bearer {r.json()['token']}"
    return http


# ---- the browser tests: Debian's Chromium driven by Playwright ----

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking"]
OUTPUT = Path(__file__).resolve().parents[1] / "test-output"


@pytest.fixture(scope="session")
def browser() -> Iterator[Browser]:
    with sync_playwright() as pw:
        chromium = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        yield chromium
        chromium.close()


@pytest.fixture
def shots(request: pytest.FixtureRequest) -> Path:
    """The test's output directory (test-output/<test>/) for its screenshots."""
    name = re.sub(r"[^A-Za-z0-9_.-]+", "_", request.node.name)
    folder = OUTPUT / name
    shutil.rmtree(folder, ignore_errors=True)
    folder.mkdir(parents=True)
    return folder


@pytest.fixture
def site(tmp_path) -> Iterator[LiveServer]:
    """A live server on a fresh SQLite file, for the browser tests that need one database."""
    with LiveServer(f"sqlite:///{tmp_path / 'web.db'}") as server:
        yield server


@pytest.fixture
def new_page(browser: Browser) -> Iterator[Callable[..., Page]]:
    """Pages in fresh browser contexts (own storage), closed after the test.

    Each page records every URL it requests, in ``page.requested``.
    """
    contexts: list[BrowserContext] = []

    def make(width: int = 1100, height: int = 900, **options: object) -> Page:
        context = browser.new_context(viewport={"width": width, "height": height}, **options)
        contexts.append(context)
        page = context.new_page()
        page.requested = []  # type: ignore[attr-defined]
        page.on("request", lambda r: page.requested.append(r.url))  # type: ignore[attr-defined]
        page.errors = []  # type: ignore[attr-defined]
        page.on("pageerror", lambda e: page.errors.append(str(e)))  # type: ignore[attr-defined]
        return page

    yield make
    for context in contexts:
        context.close()


@pytest.fixture
def pg_url() -> Iterator[str]:
    """A fresh PostgreSQL database (beside a test's SQLite one), dropped afterwards."""
    with _throwaway_postgresql() as url:
        yield url


@pytest.fixture
def redis_url() -> Iterator[str]:
    """A Redis URL with a throw-away database: the machine's server at 127.0.0.1:6379
    (its keys are this test's own, by prefix, see ``trial_prefix``), or, where none
    answers, a server of the test's own on a free port, stopped afterwards."""
    import socket
    import subprocess

    def answers(port: int) -> bool:
        with socket.socket() as s:
            s.settimeout(1.0)
            return s.connect_ex(("127.0.0.1", port)) == 0

    if answers(6379):
        yield "redis://127.0.0.1:6379/0"
        return
    from server.bots import free_port

    port = free_port()
    proc = subprocess.Popen(
        ["redis-server", "--port", str(port), "--bind", "127.0.0.1", "--save", "",
         "--appendonly", "no"],
        stdout=subprocess.DEVNULL,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 60
        while not answers(port):  # until it listens
            if proc.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError("the tests' own redis-server did not start")
            time.sleep(0.05)
        yield f"redis://127.0.0.1:{port}/0"
    finally:
        proc.terminate()
        proc.wait(timeout=30)
