"""Dependencies: one transaction per request, and the signed-in experimenter."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Annotated

from fastapi import Depends, Request
from sqlalchemy.orm import Session

from server.store.auth import authenticate
from server.store.models import Experimenter


def get_session(request: Request) -> Iterator[Session]:
    """A session whose transaction commits when the route returns (rolls back on error)."""
    with request.app.state.sessions() as session, session.begin():
        yield session


def get_reader(request: Request) -> Iterator[Session]:
    """A read-only session (no write lock on SQLite)."""
    with request.app.state.readers() as session:
        yield session


# scope="function": the transaction commits when the route returns, before the
# response goes out, so nothing is acknowledged that is not stored.
SessionDep = Annotated[Session, Depends(get_session, scope="function")]
ReaderDep = Annotated[Session, Depends(get_reader, scope="function")]


def experimenter(request: Request) -> Experimenter:
    header = request.headers.get("authorization", "")
    scheme, _, token = header.partition(" ")
    with request.app.state.readers() as session:
        return authenticate(session, token.strip() if scheme.lower() == "bearer" else None)


ExperimenterDep = Annotated[Experimenter, Depends(experimenter)]
