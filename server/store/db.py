"""Engines for SQLite (the default, a file) and PostgreSQL, and migrating them to head."""

from __future__ import annotations

import sqlite3
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from sqlalchemy import Engine, create_engine, event
from sqlalchemy.orm import Session, sessionmaker

from server.clock import SYSTEM, Clock

MIGRATIONS = Path(__file__).resolve().parents[2] / "migrations"
DEFAULT_URL = "sqlite:///influence.db"
# More connections than the server's request threads (anyio's default is 40): a
# sync route holds a thread while it waits for a connection, and a session
# gives its connection back from another thread, so with fewer connections
# than threads every thread can end up waiting for a connection no thread can
# return. On PostgreSQL that is up to 45 connections per worker process.
POOL_SIZE = 45
PG_KEPT = 20  # of those, kept open between requests (100 is PostgreSQL's default limit)
# How long a SQLite writer waits for the write lock: in SQLite's busy handler (another
# process's writer) and in the process's own queue (``_QueuedWriter``) alike.
BUSY_S = 30.0


class _QueuedWriter(sqlite3.Connection):
    """A SQLite connection whose write transactions take turns on its engine's lock.

    SQLite lets one writer in at a time, and one that finds the file locked sleeps in
    steps that grow to 100 ms before it looks again (its busy handler), while writers
    that come later may get in first: under a burst of arrivals a participant's choice
    waited that long for a lock that had been free for most of it. The threads of one
    process wait on a lock of their own instead, and the first one waiting gets in as
    soon as the transaction before it ends. Other processes (a CLI command, a second
    worker) still meet SQLite's busy handler.
    """

    writers: threading.Lock | None = None
    _holds = False

    def take_write_turn(self) -> None:
        if self.writers is None:
            return
        if not self.writers.acquire(timeout=BUSY_S):
            raise sqlite3.OperationalError("database is locked (waited for other writers)")
        self._holds = True

    def _end_turn(self) -> None:
        if self._holds:
            self._holds = False
            assert self.writers is not None
            self.writers.release()

    def commit(self) -> None:
        try:
            super().commit()
        finally:
            self._end_turn()

    def rollback(self) -> None:
        try:
            super().rollback()
        finally:
            self._end_turn()

    def close(self) -> None:
        try:
            super().close()
        finally:
            self._end_turn()


def make_engine(url: str = DEFAULT_URL, checkpoint_apart: bool = False) -> Engine:
    """An engine for ``url``: SQLite gets WAL, a busy timeout and immediate write locks.

    ``checkpoint_apart`` (the server's): no commit copies the SQLite WAL back into the
    database file (``wal_autocheckpoint=0``); a ``Checkpointer`` thread does it instead.
    Otherwise the commit that crosses the WAL's threshold runs the checkpoint and its
    fsync, and that participant's request waits for the disk.
    """
    if url.startswith("postgresql://"):
        url = "postgresql+psycopg://" + url.removeprefix("postgresql://")
    if url.startswith("sqlite"):
        writers = threading.Lock()
        engine = create_engine(
            url,
            connect_args={"timeout": BUSY_S, "check_same_thread": False, "factory": _QueuedWriter},
            pool_size=POOL_SIZE,
            max_overflow=0,
        )

        @event.listens_for(engine, "connect")
        def _sqlite_pragmas(dbapi_conn, _record) -> None:  # type: ignore[no-untyped-def]
            # Let SQLAlchemy, not the driver, open transactions (see "begin" below).
            dbapi_conn.isolation_level = None
            dbapi_conn.writers = writers
            cur = dbapi_conn.cursor()
            cur.execute("PRAGMA journal_mode=WAL")
            cur.execute(f"PRAGMA busy_timeout={int(1000 * BUSY_S)}")
            cur.execute("PRAGMA foreign_keys=ON")
            cur.execute("PRAGMA synchronous=NORMAL")
            if checkpoint_apart:
                cur.execute("PRAGMA wal_autocheckpoint=0")
            cur.close()

        @event.listens_for(engine, "begin")
        def _sqlite_begin(conn) -> None:  # type: ignore[no-untyped-def]
            # Writers take the write lock up front: a deferred transaction that
            # reads and then writes can fail with "database is locked" under
            # concurrency. Readers (see reader_factory) do not block anyone.
            if conn.get_execution_options().get("read_only", False):
                conn.exec_driver_sql("BEGIN")
                return
            writer = conn.connection.driver_connection
            writer.take_write_turn()
            try:
                conn.exec_driver_sql("BEGIN IMMEDIATE")
            except BaseException:
                writer.rollback()  # gives the turn back
                raise

        return engine
    # No pre-ping: it is one more round trip on every checkout, and on a busy machine a
    # round trip to PostgreSQL costs a context switch to its backend each time. A
    # connection the server lost (PostgreSQL restarted) fails its request once; that
    # invalidates the pool, and the client retries with the same request id.
    # Connections are kept up to PG_KEPT: opening one forks a PostgreSQL backend, and an
    # overflow connection is closed as soon as it is returned.
    return create_engine(url, pool_size=PG_KEPT, max_overflow=POOL_SIZE - PG_KEPT)


def migrate(url: str) -> None:
    """Bring the database at ``url`` to the newest Alembic revision."""
    from alembic import command
    from alembic.config import Config

    cfg = Config()
    cfg.set_main_option("script_location", str(MIGRATIONS))
    cfg.set_main_option("sqlalchemy.url", url)
    cfg.attributes["engine"] = make_engine(url)
    command.upgrade(cfg, "head")


def session_factory(engine: Engine, clock: Clock = SYSTEM) -> sessionmaker[Session]:
    """Sessions that may write; the times they store come from ``clock``."""
    return sessionmaker(engine, expire_on_commit=False, info={"clock": clock})


def clock_of(session: Session) -> Clock:
    """The clock of the app the session works for (the system's, outside an app)."""
    return session.info.get("clock", SYSTEM)


def clock_of_factory(factory: sessionmaker[Session]) -> Clock:
    """The clock the sessions of ``factory`` store their times by."""
    return factory.kw.get("info", {}).get("clock", SYSTEM)


def reader_factory(engine: Engine, per_statement: bool = False) -> sessionmaker[Session]:
    """Sessions that only read (on SQLite they take no write lock).

    ``per_statement``: on PostgreSQL each statement is its own transaction
    (autocommit), so a session of one or two lookups costs no BEGIN and ROLLBACK round
    trips. For the participant's steps, which read what they need in one statement
    (``participants.load_with_config``) and check it again under the row's lock when
    they write; not for what must see one snapshot (exports).
    """
    options: dict[str, object] = {"read_only": True}
    if per_statement and engine.dialect.name == "postgresql":
        options["isolation_level"] = "AUTOCOMMIT"
    return sessionmaker(engine.execution_options(**options), expire_on_commit=False)


@contextmanager
def transaction(factory: sessionmaker[Session]) -> Iterator[Session]:
    """One unit of work: committed on success, rolled back on any error."""
    with factory() as session, session.begin():
        yield session


class Checkpointer:
    """Copies a SQLite database's WAL into the database file every ``every_s`` seconds, on
    a thread of its own (PASSIVE: it waits for no reader or writer, and copies what it
    can). A no-op engine for PostgreSQL."""

    def __init__(self, engine: Engine, every_s: float = 1.0) -> None:
        self.engine, self.every_s = engine, every_s
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="checkpoint", daemon=True)

    def start(self) -> Checkpointer:
        if self.engine.dialect.name == "sqlite":
            self._thread.start()
        return self

    def checkpoint(self) -> tuple[int, int, int]:
        """One checkpoint now: (busy, frames in the WAL, frames copied), SQLite's answer."""
        raw = self.engine.raw_connection()
        try:
            return tuple(raw.driver_connection.execute("PRAGMA wal_checkpoint(PASSIVE)").fetchone())
        finally:
            raw.close()

    def _run(self) -> None:
        while not self._stop.wait(self.every_s):
            try:
                self.checkpoint()
            except Exception:  # a locked or busy file: the next round copies it
                pass

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=10)
        if self.engine.dialect.name == "sqlite":
            try:
                self.checkpoint()
            except Exception:  # the last connection's close checkpoints anyway
                pass
