"""``influence bots``: take a study through the HTTP API as N simulated participants."""

from __future__ import annotations

import argparse
import json

from server.cli.common import Choices, Subparsers


def _cmd_bots(args: argparse.Namespace) -> int:
    import os

    from server.bots import account, run_bots, summary

    study = args.study_name or args.study
    if not study or (args.study_name and args.study and args.study_name != args.study):
        raise ValueError("name one study: influence bots [--dry-run] STUDY (or --study STUDY)")
    token = args.token or os.environ.get("INFLUENCE_TOKEN")
    n = args.n if args.n is not None else (1 if args.dry_run else 10)
    result = run_bots(args.url, study, n, args.concurrency, args.policy, args.seed,
                      token, args.watch, in_order=args.in_order,
                      population=args.population, planted=args.planted,
                      dry_run=args.dry_run, pace=args.pace)  # fmt: skip
    if args.json:
        print(json.dumps(result))
    else:
        print(account(result) if args.dry_run else summary(result))
    return 0 if result["errors"] == 0 else 1


def _policy_names() -> list[str]:
    from server.bots import policy_names

    return policy_names()


def register(sub: Subparsers) -> None:
    bots = sub.add_parser("bots", help="take a study through the HTTP API as N participants")
    bots.add_argument("--url", default="http://127.0.0.1:8000")
    bots.add_argument("study_name", nargs="?", metavar="STUDY", help="the study (or --study)")
    bots.add_argument("--study")
    bots.add_argument(
        "--dry-run", action="store_true",
        help="take the study's preview link (needs --token): nothing counts, and the "
        "output says what a participant would meet, page by page, and the exit",
    )  # fmt: skip
    bots.add_argument("--n", type=int, help="bots (default 10; 1 with --dry-run)")
    bots.add_argument("--concurrency", type=int, default=5)
    bots.add_argument(
        "--policy",
        default="random",
        choices=Choices(_policy_names),
        metavar="POLICY",
        help="always-yield, always-pass, random, planted (see --planted), or a simulated "
        "human: stackelberg, memory, belief, bc-first4, bc-last4, outcome-learner (drawn "
        "from --population)",
    )
    bots.add_argument(
        "--planted",
        help='the planted policy\'s effect: "a=-1.4,b=0.12" (pass with probability '
        'logistic(a + b k) at interaction k), per setting "highway:a=..,b=..;roundabout:..", '
        "or learning, null, reversed",
    )
    bots.add_argument("--seed", type=int, default=0)
    bots.add_argument(
        "--in-order", action="store_true",
        help="arrive one after another (trials still run concurrently): the same data from "
        "the same seed however the threads interleave",
    )  # fmt: skip
    bots.add_argument(
        "--token",
        help="experimenter token with a role in the study, to read the right answers and "
        "the preview link (or INFLUENCE_TOKEN; --token=T if T starts with -); without one "
        "the bots answer as naive people",
    )
    bots.add_argument(
        "--watch", type=float, default=0.0, help="watch clips at this speed (1 = real time)"
    )
    bots.add_argument(
        "--pace",
        choices=["fixed", "people"],
        default="fixed",
        help="watching bots read and react in step (fixed) or each at drawn times (people)",
    )
    bots.add_argument(
        "--population",
        help="population file the outcome-learner bots are drawn from (default: the shipped one)",
    )
    bots.add_argument("--json", action="store_true")
    bots.set_defaults(func=_cmd_bots)
