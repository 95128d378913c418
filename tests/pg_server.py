"""The PostgreSQL server the tests use: the machine's, or a throw-away cluster of their own.

``INFLUENCE_TEST_PG`` names the server (its admin database's URL, trust auth);
by default the machine's at 127.0.0.1:5432. When it does not answer, the tests
run a cluster of their own from the installed binaries (Debian's
``/usr/lib/postgresql/*/bin``): ``initdb`` into a temporary directory, a free
port on the loopback interface, stopped and removed when the tests end. As
root, whom PostgreSQL refuses to run as, it runs as the ``postgres`` user.
"""

from __future__ import annotations

import atexit
import glob
import os
import shutil
import subprocess
import tempfile
from pathlib import Path
from urllib.parse import urlsplit, urlunsplit

import psycopg

from server.bots import free_port

ENV = "INFLUENCE_TEST_PG"
MACHINE = "postgresql://postgres@127.0.0.1:5432/postgres"


def answers(url: str) -> bool:
    try:
        with psycopg.connect(url, connect_timeout=5):
            return True
    except psycopg.OperationalError:
        return False


def binaries() -> Path:
    """The newest installed PostgreSQL's programs (initdb, pg_ctl)."""
    found = sorted(glob.glob("/usr/lib/postgresql/*/bin/initdb"), key=_version)
    if found:
        return Path(found[-1]).parent
    on_path = shutil.which("initdb")
    if on_path:
        return Path(on_path).parent
    raise RuntimeError(
        "no PostgreSQL answers and none is installed to start one: "
        "install Debian's postgresql package (make test does)"
    )


def _version(initdb: str) -> int:
    return int(Path(initdb).parts[-3]) if Path(initdb).parts[-3].isdigit() else 0


class Cluster:
    """A PostgreSQL cluster of the tests' own, in a temporary directory."""

    def __init__(self) -> None:
        self.bin = binaries()
        self.root = Path(tempfile.mkdtemp(prefix="influence-test-pg-"))
        self.data = self.root / "data"
        self.port = free_port()
        # PostgreSQL will not run as root: as root, the cluster is the postgres user's.
        self.as_user = ["runuser", "-u", "postgres", "--"] if os.geteuid() == 0 else []
        if self.as_user:
            shutil.chown(self.root, "postgres", "postgres")

    @property
    def admin_url(self) -> str:
        return f"postgresql://postgres@127.0.0.1:{self.port}/postgres"

    def _run(self, program: str, *args: str) -> None:
        done = subprocess.run(
            [*self.as_user, str(self.bin / program), *args],
            capture_output=True,
            text=True,
            timeout=120,
        )
        if done.returncode != 0:
            raise RuntimeError(f"{program} failed ({done.returncode}): {done.stderr.strip()}")

    def start(self) -> Cluster:
        self._run(
            "initdb", "-D", str(self.data), "-U", "postgres", "--auth=trust",
            "--encoding=UTF8", "--no-sync", "--no-instructions",
        )  # fmt: skip
        # Durability is not under test here: no fsync keeps the cluster quick.
        options = (
            f"-p {self.port} -k {self.root} -c listen_addresses=127.0.0.1 "
            "-c fsync=off -c synchronous_commit=off -c full_page_writes=off "
            "-c max_connections=300"
        )
        self._run(
            "pg_ctl", "-D", str(self.data), "-l", str(self.root / "log"),
            "-w", "-t", "60", "-o", options, "start",
        )  # fmt: skip
        return self

    def stop(self) -> None:
        try:
            self._run("pg_ctl", "-D", str(self.data), "-m", "immediate", "-w", "stop")
        finally:
            shutil.rmtree(self.root, ignore_errors=True)


class Server:
    """The server in use, found (or started) on first use."""

    def __init__(self) -> None:
        self._admin: str | None = None
        self.cluster: Cluster | None = None

    @property
    def admin_url(self) -> str:
        if self._admin is None:
            wanted = os.environ.get(ENV, MACHINE)
            if answers(wanted):
                self._admin = wanted
            else:
                self.cluster = Cluster().start()
                self._admin = self.cluster.admin_url
        return self._admin

    def database_url(self, name: str) -> str:
        """SQLAlchemy's URL of database ``name`` on this server."""
        parts = urlsplit(self.admin_url)
        return urlunsplit(parts._replace(scheme="postgresql+psycopg", path=f"/{name}"))

    def close(self) -> None:
        if self.cluster is not None:
            self.cluster.stop()
            self.cluster = None
            self._admin = None


# One for the whole run: pytest loads tests/conftest.py as ``conftest`` and the tests
# import it again as ``tests.conftest``; both use this one, so one cluster is started.
PG = Server()
atexit.register(PG.close)  # also when the session's own teardown is never reached
