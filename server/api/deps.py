"""Request-scoped pieces: the write transaction, a read session, the signed-in experimenter
and their role in the study a route names."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager
from dataclasses import dataclass
from typing import Annotated

from fastapi import Depends, Request
from sqlalchemy.orm import Session

from server.api.services import services_of
from server.store import roles
from server.store.audit import Actor
from server.store.auth import Caller, authenticate, require_own_password
from server.store.db import transaction
from server.store.errors import Forbidden


def writing(request: Request) -> AbstractContextManager[Session]:
    """The request's one write transaction, opened and committed in the route's own thread.

    Not a yield-dependency on purpose: FastAPI runs a sync dependency's
    setup and teardown on pool threads of their own, so a transaction would
    begin in one thread and commit in another, and with every thread busy
    waiting for SQLite's write lock, the holder could never get a thread to
    commit and release it. The route commits before it answers.
    """
    return transaction(services_of(request.app).sessions)


def get_reader(request: Request) -> Iterator[Session]:
    """A read-only session (no write lock on SQLite)."""
    with services_of(request.app).readers() as session:
        yield session


ReaderDep = Annotated[Session, Depends(get_reader, scope="function")]


def signed_in(request: Request) -> Caller:
    """The caller of a good token, even one whose password an admin reset (only the routes
    that change the password, sign out and say who is signed in take this one)."""
    header = request.headers.get("authorization", "")
    scheme, _, token = header.partition(" ")
    with services_of(request.app).readers() as session:
        return authenticate(
            session,
            token.strip() if scheme.lower() == "bearer" else None,
            services_of(request.app).clock.now(),
        )


SignedInDep = Annotated[Caller, Depends(signed_in)]


def experimenter(caller: SignedInDep) -> Caller:
    """The signed-in experimenter, once they have their own password (403 until then)."""
    return require_own_password(caller)


ExperimenterDep = Annotated[Caller, Depends(experimenter)]


def admin(caller: ExperimenterDep) -> Caller:
    if not caller.is_admin:
        raise Forbidden("this needs an admin account (admins create accounts and studies)")
    return caller


AdminDep = Annotated[Caller, Depends(admin)]


@dataclass(frozen=True)
class Access:
    """The caller's role in the study named by the route's ``{name}``."""

    caller: Caller
    study_id: int
    study: str
    role: str

    @property
    def actor(self) -> Actor:
        return Actor(self.caller.id, self.caller.username)


def _at_least(minimum: str) -> Callable[..., Access]:
    def check(name: str, request: Request, caller: ExperimenterDep) -> Access:
        with services_of(request.app).readers() as session:
            study, role = roles.require(session, caller, name, minimum)
            return Access(caller, study.id, study.name, role)

    check.__name__ = f"{minimum}_role"
    return check


ViewerDep = Annotated[Access, Depends(_at_least("viewer"))]
EditorDep = Annotated[Access, Depends(_at_least("editor"))]
OwnerDep = Annotated[Access, Depends(_at_least("owner"))]
