"""The application factory."""

from __future__ import annotations

import asyncio
import gc
import os
import secrets
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.middleware.cors import CORSMiddleware
from fastapi.responses import JSONResponse
from fastapi.staticfiles import StaticFiles

from server import __version__
from server.api import bench, experimenter, pages, participant, realtime, threads
from server.api.cut_drives import store_cut_drives
from server.api.headers import ResponseHeaders
from server.api.heartbeat import Heartbeat
from server.api.limits import BodyLimit
from server.api.schemas import InvalidRequest
from server.api.services import Services
from server.api.web import WEB
from server.clock import SYSTEM, Clock
from server.realtime.drives import Drives
from server.realtime.planning import Planning
from server.realtime.relay import relay_for
from server.settings import Settings
from server.sim import scenarios
from server.store.auth import TooManyAttempts
from server.store.db import (
    Checkpointer,
    make_engine,
    migrate,
    reader_factory,
    session_factory,
    transaction,
)
from server.store.errors import StoreError
from server.store.studies import ensure_study
from server.study import presets
from server.study.cluster import DaskPool
from server.study.precompute import Busy, TrialCache
from server.study.trial import still
from server.study.trial_store import RedisTrials

# Tells the worker processes behind one port apart, without naming a process id.
WORKER = secrets.token_hex(4)


def app_from_env() -> FastAPI:
    """The app of one of several worker processes (``influence serve --workers N``).

    The parent process has migrated the database and created the demo study.
    """
    settings = Settings()  # the parent put its settings in the environment
    return create_app(
        settings.db, settings=settings, run_migrations=False, demo=False, trial_processes=True
    )


def prepare(db_url: str) -> None:
    """Migrate the database, make sure the demo study exists, store the drives a killed
    server left (``cut_drives``)."""
    migrate(db_url)
    engine = make_engine(db_url)
    try:
        with transaction(session_factory(engine)) as session:
            for config in presets.DEMOS:
                ensure_study(session, config)
        store_cut_drives(session_factory(engine), reader_factory(engine))
    finally:
        engine.dispose()


def create_app(
    db_url: str,
    *,
    run_migrations: bool = True,
    demo: bool = True,
    trial_processes: bool = False,
    settings: Settings | None = None,
    clock: Clock = SYSTEM,
    max_live_drives: int | None = None,
    trials: TrialCache | None = None,
) -> FastAPI:
    """One app per database: migrates it, makes sure the demo study exists, serves.

    ``settings``: token lifetime, sign-in limit, allowed origins (default: the
    environment's). ``clock`` is where time comes from: stored times, time-outs,
    the live drives' ticks. ``max_live_drives``: live drives this process runs at
    once (default: the settings'). ``trials``: the simulation cache (default: one
    of its own, in worker processes if ``trial_processes``, as are the live drives'
    robot plans).
    """

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        threads.size_general_pool()
        if run_migrations:
            migrate(db_url)
        if demo:
            with transaction(services.sessions) as session:
                for config in presets.DEMOS:
                    ensure_study(session, config)
        heartbeat = Heartbeat(
            services.sessions, services.readers, settings.beat_s, settings.dead_after_s
        )
        services.instance = heartbeat.instance  # what this process's drives' holds name
        await asyncio.to_thread(heartbeat.sweep)  # drives left by processes dead already
        heartbeat.start()
        await services.relay.start()
        if trial_processes:
            services.planning.warm()
        checkpoints = Checkpointer(services.engine).start()
        if trial_processes:  # a server's own process (tests run many apps in one process)
            # What start-up made (modules, pandas among them; scenes; handles) lives as long
            # as the server. Frozen, a full collection no longer walks its ~140k objects:
            # that took 38 ms on a quiet machine and 60-90 ms under 50 participants, and a
            # choice caught behind it waited that long.
            gc.collect()
            gc.freeze()
        yield
        await heartbeat.stop()
        checkpoints.stop()
        await services.relay.stop()
        services.planning.shutdown()
        services.trials.shutdown()
        services.engine.dispose()

    # No Swagger UI: it loads scripts from a CDN, which the security policy forbids.
    app = FastAPI(
        title="influence-study",
        version=__version__,
        lifespan=lifespan,
        docs_url=None,
        redoc_url=None,
    )
    settings = settings or Settings(db=db_url)
    engine = make_engine(db_url, checkpoint_apart=True)
    # One simulation process and one planning process per core for the whole server,
    # shared out among its workers: more processes than cores only add context switches
    # between them (two workers on two cores had four of each).
    per_core = max(1, (os.cpu_count() or 1) // settings.workers)
    store = RedisTrials(settings.trial_store) if settings.trial_store else None
    if trials is None and settings.scheduler:  # the cluster simulates, for every host
        pool = DaskPool(settings.scheduler)
        trials = TrialCache(
            workers=pool.threads, pool=pool, batch=settings.trial_batch, store=store
        )
    geometry = {name: scenarios.get(name).to_dict() for name in scenarios.names()}
    services = Services(
        settings=settings,
        engine=engine,
        clock=clock,
        sessions=session_factory(engine, clock),
        readers=reader_factory(engine),
        lookups=reader_factory(engine, per_statement=True),
        trial_threads=threads.trial_limiter(),
        trials=trials
        or TrialCache(
            workers=per_core,
            processes=trial_processes,
            shared=settings.trial_dir or None,
            batch=settings.trial_batch,
            store=store,
        ),
        drives=Drives(max_live_drives or settings.max_live_drives),
        # The live robots plan in processes too (threads with trial_processes off, as in
        # tests).
        planning=Planning(processes=trial_processes, size=per_core),
        # How a drive's sockets reach each other across workers: LISTEN/NOTIFY on PostgreSQL.
        relay=relay_for(db_url),
        worker=WORKER,
        geometry=geometry,
        scenes={
            name: {"scenario": geometry[name], "still": still(scenarios.get(name))}
            for name in scenarios.names()
        },
    )
    app.state.services = services

    app.add_middleware(BodyLimit)
    if settings.allowed_origins:
        # Pages of these origins may call the API with a bearer token (never cookies).
        app.add_middleware(
            CORSMiddleware,
            allow_origins=settings.allowed_origins,
            allow_methods=["GET", "POST", "PUT", "DELETE"],
            allow_headers=["authorization", "content-type"],
            expose_headers=["retry-after", "content-disposition"],
        )
    app.add_middleware(ResponseHeaders, worker=WORKER)  # outermost: every answer has them

    @app.exception_handler(StoreError)
    async def _store_error(_: Request, exc: StoreError) -> JSONResponse:
        body: dict[str, object] = {"detail": exc.message, **exc.extra}
        headers = {"www-authenticate": "Bearer"} if exc.status == 401 else {}
        if isinstance(exc, TooManyAttempts):
            headers["retry-after"] = str(exc.retry_after)
        return JSONResponse(body, status_code=exc.status, headers=headers)

    @app.exception_handler(Busy)
    async def _busy(_: Request, exc: Busy) -> JSONResponse:
        # Nothing was stored: the page retries the same request (id) after this long.
        headers = {"retry-after": str(exc.retry_after)}
        return JSONResponse({"detail": str(exc)}, status_code=503, headers=headers)

    @app.exception_handler(RequestValidationError)
    async def _invalid(_: Request, exc: RequestValidationError) -> JSONResponse:
        # By field, the body's own name left out: ``conditions.0.planner: unknown planner``.
        errors = [
            {"field": ".".join(str(p) for p in e["loc"] if p != "body"),
             "message": e["msg"].removeprefix("Value error, ")}
            for e in exc.errors()
        ]  # fmt: skip
        detail = "; ".join(f"{e['field']}: {e['message']}" for e in errors)
        return JSONResponse({"detail": detail, "errors": errors}, status_code=422)

    @app.get("/healthz", include_in_schema=False)
    def healthz() -> dict[str, str]:
        return {"status": "ok", "version": __version__}

    if os.environ.get("INFLUENCE_BENCH") == "1":
        app.include_router(bench.router)
    app.include_router(participant.router)
    app.include_router(realtime.router)
    app.include_router(experimenter.router)
    app.include_router(pages.router)
    app.mount("/static", StaticFiles(directory=WEB), name="static")
    _describe_invalid_requests(app)
    return app


def _describe_invalid_requests(app: FastAPI) -> None:
    """Make the description's 422 the one ``_invalid`` sends, not FastAPI's default.

    FastAPI refers every route's 422 to ``HTTPValidationError``; its body is replaced
    with ours, so clients (and the fuzzer) read what the server really answers.
    """
    described = app.openapi

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            spec = described()
            schemas = spec.setdefault("components", {}).setdefault("schemas", {})
            ours = InvalidRequest.model_json_schema(ref_template="#/components/schemas/{model}")
            schemas.update(ours.pop("$defs", {}))
            schemas["HTTPValidationError"] = ours
            schemas.pop("ValidationError", None)
            app.openapi_schema = spec
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]
