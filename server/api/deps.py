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


SessionDep = Annotated[Session, Depends(get_session)]


def experimenter(request: Request, session: SessionDep) -> Experimenter:
    header = request.headers.get("authorization", "")
    scheme, _, token = header.partition(" ")
    return authenticate(session, token.strip() if scheme.lower() == "bearer" else None)


ExperimenterDep = Annotated[Experimenter, Depends(experimenter)]
