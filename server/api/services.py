"""What the routes use, typed: the database's session factories, the clock, the
simulation cache, the live drives, ... made once per app by ``create_app``.

A route takes them as a dependency (``services: ServicesDep``, as the
full-stack-fastapi-template takes its ``SessionDep``); code given only a request, a
WebSocket or the app reads them with ``services_of``. Nothing else is kept on
``app.state``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Annotated, Any

from fastapi import Depends
from starlette.requests import HTTPConnection

if TYPE_CHECKING:
    import anyio
    from sqlalchemy import Engine
    from sqlalchemy.orm import Session, sessionmaker
    from starlette.applications import Starlette

    from server.clock import Clock
    from server.realtime.drives import Drives
    from server.realtime.planning import Planning
    from server.realtime.relay import Relay
    from server.settings import Settings
    from server.study.precompute import TrialCache


@dataclass(eq=False)
class Services:
    settings: Settings
    engine: Engine
    clock: Clock
    sessions: sessionmaker[Session]  # writes: one transaction per request
    readers: sessionmaker[Session]  # reads, one snapshot per session
    lookups: sessionmaker[Session]  # reads of a statement each (no snapshot held)
    trial_threads: anyio.CapacityLimiter  # the trial routes' own thread pool
    trials: TrialCache  # simulated trials: the clip and both outcomes
    drives: Drives  # the live drives running in this process
    planning: Planning  # the live robots' planning processes
    relay: Relay  # a drive's messages across workers
    worker: str  # this process's name in the headers
    geometry: dict[str, dict[str, Any]]  # each scenario as the pages draw it
    scenes: dict[str, dict[str, Any]]  # and one typical start of each
    instance: str = ""  # this process's heartbeat id, set at start-up


def services_of(app: Starlette) -> Services:
    """The app's services (from a request, a WebSocket or a lifespan: ``x.app``)."""
    services: Services = app.state.services
    return services


def _services(connection: HTTPConnection) -> Services:
    return services_of(connection.app)


ServicesDep = Annotated[Services, Depends(_services)]
