"""Engines for SQLite (the default, a file) and PostgreSQL, and migrating them to head."""

from __future__ import annotations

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


def make_engine(url: str = DEFAULT_URL) -> Engine:
    """An engine for ``url``: SQLite gets WAL, a busy timeout and immediate write locks."""
    if url.startswith("postgresql://"):
        url = "postgresql+psycopg://" + url.removeprefix("postgresql://")
    if url.startswith("sqlite"):
        engine = create_engine(
            url,
            connect_args={"timeout": 30, "check_same_thread": False},
            pool_size=POOL_SIZE,
            max_overflow=0,
        )

        @event.listens_for(engine, "connect")
        def _sqlite_pragmas(dbapi_conn, _record) -> None:  # type: ignore[no-untyped-def]
            # Let SQLAlchemy, not the driver, open transactions (see "begin" below).
            dbapi_conn.isolation_level = None
            cur = dbapi_conn.cursor()
            cur.execute("PRAGMA journal_mode=WAL")
            cur.execute("PRAGMA busy_timeout=30000")
            cur.execute("PRAGMA foreign_keys=ON")
            cur.execute("PRAGMA synchronous=NORMAL")
            cur.close()

        @event.listens_for(engine, "begin")
        def _sqlite_begin(conn) -> None:  # type: ignore[no-untyped-def]
            # Writers take the write lock up front: a deferred transaction that
            # reads and then writes can fail with "database is locked" under
            # concurrency. Readers (see reader_factory) do not block anyone.
            read_only = conn.get_execution_options().get("read_only", False)
            conn.exec_driver_sql("BEGIN" if read_only else "BEGIN IMMEDIATE")

        return engine
    return create_engine(url, pool_size=10, max_overflow=POOL_SIZE - 10, pool_pre_ping=True)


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


def reader_factory(engine: Engine) -> sessionmaker[Session]:
    """Sessions that only read (on SQLite they take no write lock)."""
    return sessionmaker(engine.execution_options(read_only=True), expire_on_commit=False)


@contextmanager
def transaction(factory: sessionmaker[Session]) -> Iterator[Session]:
    """One unit of work: committed on success, rolled back on any error."""
    with factory() as session, session.begin():
        yield session
