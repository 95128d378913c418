"""``influence bench``: a benchmark against its baseline, measured in the same run."""

from __future__ import annotations

import argparse
import json
import sys

from server.cli.common import Subparsers


def _cmd_bench(args: argparse.Namespace) -> int:
    if args.target == "sim":
        from bench.sim import run

        result = run(batch=args.batch, steps=args.steps, baseline_worlds=args.baseline_worlds)
    elif args.target == "server":
        from bench.server import run as run_server

        levels = tuple(int(n) for n in args.levels.split(","))
        paths = tuple(args.paths.split(","))
        result = run_server(
            db=args.db, watch=args.watch, levels=levels, paths=paths, pace=args.pace
        )
    elif args.target == "realtime":
        from bench.realtime import run as run_realtime

        result = run_realtime(pg=args.pg_server)
    elif args.target == "simulate":
        from bench.simulate import run as run_simulate

        result = run_simulate(
            interactions=args.interactions, processes=args.processes,
            progress=not args.json or sys.stderr.isatty(),
        )  # fmt: skip
    elif args.target == "planner":
        from bench.planner import run as run_planner

        result = run_planner(states=args.states, progress=not args.json or sys.stderr.isatty())
    elif args.target == "trial":
        from bench.trial import run as run_trial

        result = run_trial(progress=not args.json or sys.stderr.isatty())
    elif args.target == "hosts":
        from bench.two_hosts import run as run_hosts

        result = run_hosts()
    elif args.target == "power":
        from bench.power import run as run_power

        result = run_power(replicates=args.replicates)
    else:  # argparse's choices keep anything else out
        raise AssertionError(args.target)
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        for row in result if isinstance(result, list) else [result]:
            for key, value in row.items():
                print(f"{key:<32}{value}")
            print()
    return 0


def register(sub: Subparsers) -> None:
    bench = sub.add_parser(
        "bench", help="run a benchmark against its baseline, measured in the same run"
    )
    bench.add_argument(
        "target",
        choices=["sim", "planner", "simulate", "server", "realtime", "power", "trial", "hosts"],
        help="what to benchmark",
    )
    bench.add_argument("--json", action="store_true", help="print one JSON object")
    bench.add_argument(
        "--replicates", type=int, default=1000, help="power: replicate studies per check"
    )
    bench.add_argument(
        "--batch", type=int, default=8192, help="worlds stepped at once (default 8192)"
    )
    bench.add_argument("--steps", type=int, default=100, help="steps per world (default 100)")
    bench.add_argument(
        "--baseline-worlds", type=int, default=200, help="worlds run by the object-per-car baseline"
    )
    bench.add_argument(
        "--states", type=int, default=12, help="planner: sampled states per scenario (default 12)"
    )
    bench.add_argument(
        "--interactions",
        type=int,
        default=100,
        help="simulate: interactions per pair of the paper's grid (default 100)",
    )
    bench.add_argument(
        "--processes", type=int, help="simulate: worker processes (default: every core)"
    )
    bench.add_argument(
        "--db",
        help="server: database URL (default: a throw-away SQLite file and PostgreSQL database)",
    )
    bench.add_argument(
        "--levels", default="1,10,50,200", help="server: participants at once (default 1,10,50,200)"
    )
    bench.add_argument(
        "--paths",
        default="baseline,lockstep",
        help="server: the simulation paths to run, baseline (one trial a task, as before "
        "issue 29) and lockstep (default both)",
    )
    bench.add_argument(
        "--pace",
        choices=["fixed", "people"],
        default="fixed",
        help="server: bots read and react in step (fixed, default) or each at its own "
        "drawn times, as people do (people)",
    )
    bench.add_argument(
        "--watch",
        type=float,
        default=1.0,
        help="server: bots watch clips at this speed (1 = real time)",
    )
    bench.add_argument(
        "--pg-server",
        help="realtime: the PostgreSQL server its two-worker rows make a throw-away database on "
        "(default postgresql://postgres@127.0.0.1:5432/postgres)",
    )
    bench.set_defaults(func=_cmd_bench)
