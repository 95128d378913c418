"""Request-scoped pieces: the write transaction, a read session, the signed-in experimenter."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import AbstractContextManager
from typing import Annotated

from fastapi import Depends, Request
from sqlalchemy.orm import Session

from server.store.auth import authenticate
from server.store.db import transaction
from server.store.models import Experimenter


def writing(request: Request) -> AbstractContextManager[Session]:
    """The request's one write transaction, opened and committed in the route's own thread.

    Not a yield-dependency on purpose: FastAPI runs a sync dependency's
    setup and teardown on pool threads of their own, so a transaction would
    begin in one thread and commit in another, and with every thread busy
    waiting for SQLite's write lock, the holder could never get a thread to
    commit and release it. The route commits before it answers.
    """
    return transaction(request.app.state.sessions)


def get_reader(request: Request) -> Iterator[Session]:
    """A read-only session (no write lock on SQLite)."""
    with request.app.state.readers() as session:
        yield session


ReaderDep = Annotated[Session, Depends(get_reader, scope="function")]


def experimenter(request: Request) -> Experimenter:
    header = request.headers.get("authorization", "")
    scheme, _, token = header.partition(" ")
    with request.app.state.readers() as session:
        return authenticate(session, token.strip() if scheme.lower() == "bearer" else None)


ExperimenterDep = Annotated[Experimenter, Depends(experimenter)]
