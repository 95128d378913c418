"""``influence serve`` in a process group of its own, killed with SIGKILL and restarted,
for the tests and benchmarks of servers that die: an admin account, and waiting for what a
working server does in time."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable

import httpx

from server.bots import free_port, wait_until_up

PASSWORD = "correct horse battery"
# A server process beats every half second and is dead after five: a killed server's live
# drives are cut within seconds, not the deployment default's half minute, and a live one
# that a loaded test run keeps off the cores for a few seconds is not taken for dead.
FAST_BEATS = {"INFLUENCE_BEAT_S": "0.5", "INFLUENCE_DEAD_AFTER_S": "5"}


DEADLINE_S = 180.0  # for everything one condition waits for; never reached on a working server
# For a spawned server to answer: a quiet machine takes seconds, but a 2-worker server
# starting beside three other test processes once took over the 60 s default.
STARTUP_S = DEADLINE_S


def wait_for(what: str, done: Callable[[], bool], deadline_s: float = DEADLINE_S) -> None:
    deadline = time.monotonic() + deadline_s
    while not done():
        if time.monotonic() > deadline:
            raise AssertionError(f"waited {deadline_s:.0f} s for {what}")
        time.sleep(0.05)


class Served:
    """``influence serve`` in its own process group, killed and restarted on one port."""

    def __init__(self, db: str, workers: int, env: dict[str, str] | None = None) -> None:
        self.db, self.workers = db, workers
        self.env = {**os.environ, **FAST_BEATS, **(env or {})}
        self.port = free_port()
        self.proc: subprocess.Popen[bytes] | None = None
        self.kills = 0

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def start(self) -> None:
        cmd = [
            sys.executable, "-m", "server.cli", "serve", "--db", self.db,
            "--port", str(self.port), "--workers", str(self.workers), "--log-level", "warning",
        ]  # fmt: skip
        self.proc = subprocess.Popen(
            cmd, start_new_session=True, env=self.env,
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        )  # fmt: skip
        wait_until_up(self.url, timeout=DEADLINE_S)

    def kill(self) -> None:
        """SIGKILL to every process of the server's group; returns once all are gone."""
        assert self.proc is not None
        group = self.proc.pid  # the group's leader: its id is the group's
        os.killpg(group, signal.SIGKILL)
        self.proc.wait()
        wait_for("every process of the killed server to end", lambda: not _alive(group))
        self.kills += 1

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait()


def _alive(group: int) -> bool:
    try:
        os.killpg(group, 0)
    except ProcessLookupError:
        return False
    return True


def admin_token(db: str, url: str) -> str:
    """An admin account made with ``influence admin create``, and its token."""
    subprocess.run(
        [sys.executable, "-m", "server.cli", "admin", "create", "--db", db,
         "--username", "ada", "--password-stdin", "--admin"],
        input=f"{PASSWORD}\n", text=True, check=True, capture_output=True,
    )  # fmt: skip
    # Signing in runs scrypt: on a loaded machine it takes longer than httpx's 5 s default.
    r = httpx.post(
        f"{url}/api/admin/token", json={"username": "ada", "password": PASSWORD}, timeout=60
    )
    r.raise_for_status()
    return r.json()["token"]
