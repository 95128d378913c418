"""``influence serve``, ``migrate`` and ``demo``: serving the studies and the database they need."""

from __future__ import annotations

import argparse
import json
import sys

from server import __version__
from server.cli.common import DEFAULT_URL, Subparsers


def _cmd_serve(args: argparse.Namespace) -> int:
    import os

    import uvicorn
    from pydantic import ValidationError

    from server.api.app import create_app, prepare
    from server.api.limits import UVICORN
    from server.settings import from_arguments

    try:
        settings = from_arguments(args)
    except ValidationError as exc:
        for e in exc.errors():
            field = ".".join(str(p) for p in e["loc"])
            message = e["msg"].removeprefix("Value error, ")
            print(f"error: {field}: {message}" if field else f"error: {message}", file=sys.stderr)
        return 2
    if settings.workers > 1 and settings.db.startswith("sqlite"):
        print(
            "error: --workers > 1 needs PostgreSQL (--db postgresql+psycopg://...): SQLite "
            "allows one writer at a time and its file cannot be shared safely by many servers",
            file=sys.stderr,
        )
        return 2
    if settings.scheduler:
        from server.study.cluster import reachable

        why = reachable(settings.scheduler)
        if why is not None:
            print(f"error: {why}", file=sys.stderr)
            return 2
    if settings.trial_store:
        why = _trial_store_unreachable(settings.trial_store)
        if why is not None:
            print(f"error: {why}", file=sys.stderr)
            return 2
    base = f"http://{settings.host}:{settings.port}"
    print(
        f"influence-study {__version__} serving {_without_password(settings.db)} with "
        f"{settings.workers} worker(s)"
    )
    print(f"demo study participant link: {base}/s/demo")
    prolific = "PROLIFIC_PID={{%PROLIFIC_PID%}}&STUDY_ID={{%STUDY_ID%}}&SESSION_ID={{%SESSION_ID%}}"
    print(f"  Prolific: {base}/s/demo?{prolific}")
    print(f"in-person demos: {base}/s/demo-driving (drive live), {base}/s/demo-drone (a drone)")
    print(f"experimenter pages: {base}/admin (accounts: influence admin create)")
    sys.stdout.flush()
    server = {
        "host": settings.host, "port": settings.port, "log_level": settings.log_level,
        "forwarded_allow_ips": settings.forwarded_allow_ips, **UVICORN,
    }  # fmt: skip
    if settings.workers == 1:
        app = create_app(settings.db, settings=settings, trial_processes=True)
        uvicorn.run(app, **server)
        return 0
    from server.study.precompute import shared_directory

    prepare(settings.db)  # once, before the workers start
    with shared_directory(settings.trial_dir) as trial_dir:  # the workers' simulated trials
        settings = settings.model_copy(update={"trial_dir": trial_dir})
        os.environ.update(settings.environment())  # each worker reads the same settings
        uvicorn.run("server.api.app:app_from_env", factory=True, workers=settings.workers, **server)
    return 0


def _trial_store_unreachable(url: str) -> str | None:
    try:
        from server.study.trial_store import RedisTrials

        store = RedisTrials(url)
    except ImportError:
        return "--trial-store needs the redis package: pip install -e '.[cluster]'"
    except ValueError as exc:  # not a Redis URL
        return f"--trial-store {url}: {exc}"
    try:
        return store.reachable()
    finally:
        store.close()


def _without_password(url: str) -> str:
    """The database URL as it may be printed (a log must not carry the password)."""
    from sqlalchemy.engine import make_url

    try:
        return make_url(url).render_as_string(hide_password=True)
    except Exception:  # an unparsable URL fails loudly at connect time instead
        return "(database URL)"


def _cmd_migrate(args: argparse.Namespace) -> int:
    from server.store.db import migrate

    migrate(args.db)
    print(f"{args.db} is at the newest schema")
    return 0


def _cmd_demo(args: argparse.Namespace) -> int:
    from server.sim.demo import run_demo

    rows = run_demo(seed=args.seed)
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    print(f"One simulated interaction per scenario (seed {args.seed}); the robot cruises,")
    print("the human drives its route at 90% of its top speed.\n")
    header = (
        f"{'scenario':<13}{'progress m':>11}{'progress px':>12}{'first':>7}"
        f"{'collision':>10}{'min gap m':>10}{'reversed s':>11}"
    )
    print(header)
    print("-" * len(header))
    for r in rows:
        print(
            f"{r['scenario']:<13}{r['lane_progress_m']:>11.2f}{r['lane_progress_px']:>12.1f}"
            f"{r['first']:>7}{'yes' if r['collision'] else 'no':>10}"
            f"{r['min_distance_m']:>10.2f}{r['robot_reversed_s']:>11.1f}"
        )
    return 0


def register(sub: Subparsers) -> None:
    serve = sub.add_parser(
        "serve",
        help="migrate the database and serve the studies over HTTP",
        description="Migrate the database and serve the studies over HTTP. Every setting "
        "can also come from the environment (INFLUENCE_<NAME>) or an env file; an option "
        "given here wins.",
    )
    from server.settings import add_arguments

    add_arguments(serve)
    serve.set_defaults(func=_cmd_serve)

    mig = sub.add_parser("migrate", help="bring a database to the newest schema")
    mig.add_argument("--db", default=DEFAULT_URL, help=f"database URL (default {DEFAULT_URL})")
    mig.set_defaults(func=_cmd_migrate)

    demo = sub.add_parser(
        "demo", help="simulate one interaction of each scenario and print its outcome"
    )
    demo.add_argument("--seed", type=int, default=0, help="seed of the initial states (default 0)")
    demo.add_argument("--json", action="store_true", help="print JSON instead of a table")
    demo.set_defaults(func=_cmd_demo)
