"""The ``influence`` command line."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence

from server import __version__

DEFAULT_URL = "sqlite:///influence.db"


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


def _cmd_serve(args: argparse.Namespace) -> int:
    import uvicorn

    from server.api.app import create_app

    app = create_app(args.db)
    base = f"http://{args.host}:{args.port}"
    print(f"influence-study {__version__} serving {args.db}")
    print(f"demo study participant link: {base}/s/demo")
    prolific = "PROLIFIC_PID={{%PROLIFIC_PID%}}&STUDY_ID={{%STUDY_ID%}}&SESSION_ID={{%SESSION_ID%}}"
    print(f"  Prolific: {base}/s/demo?{prolific}")
    uvicorn.run(app, host=args.host, port=args.port, log_level="info")
    return 0


def _cmd_migrate(args: argparse.Namespace) -> int:
    from server.store.db import migrate

    migrate(args.db)
    print(f"{args.db} is at the newest schema")
    return 0


def _cmd_scenarios(args: argparse.Namespace) -> int:
    from server.sim import scenarios

    if args.name:
        try:
            print(json.dumps(scenarios.get(args.name).to_dict(), indent=2))
        except KeyError as exc:
            print(f"error: {exc.args[0]}", file=sys.stderr)
            return 2
        return 0
    for name in scenarios.names():
        print(f"{name:<13}{scenarios.get(name).title}")
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    if args.target == "sim":
        from bench.sim import run

        result = run(batch=args.batch, steps=args.steps, baseline_worlds=args.baseline_worlds)
    elif args.target == "planner":
        from bench.planner import run as run_planner

        result = run_planner(states=args.states, progress=not args.json or sys.stderr.isatty())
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


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="influence",
        description="Study how robots influence people over long-term, repeated interaction.",
    )
    parser.add_argument("--version", action="version", version=f"influence-study {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    serve = sub.add_parser("serve", help="migrate the database and serve the studies over HTTP")
    serve.add_argument("--db", default=DEFAULT_URL, help=f"database URL (default {DEFAULT_URL})")
    serve.add_argument(
        "--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1)"
    )
    serve.add_argument("--port", type=int, default=8000, help="port (default 8000)")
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

    scen = sub.add_parser("scenarios", help="list the registered scenarios, or print one as JSON")
    scen.add_argument(
        "name", nargs="?", help="print this scenario's geometry and parameters as JSON"
    )
    scen.set_defaults(func=_cmd_scenarios)

    bench = sub.add_parser(
        "bench", help="run a benchmark against its baseline, measured in the same run"
    )
    bench.add_argument("target", choices=["sim", "planner"], help="what to benchmark")
    bench.add_argument("--json", action="store_true", help="print one JSON object")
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
    bench.set_defaults(func=_cmd_bench)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
