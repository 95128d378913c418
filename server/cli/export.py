"""``influence export``: a study's tables, streamed to CSV or JSON files."""

from __future__ import annotations

import argparse

from server.cli.common import DEFAULT_URL, Choices, Subparsers, sessions


def _table_names() -> list[str]:
    from server.store.exports import table_names

    return table_names()


def _cmd_export(args: argparse.Namespace) -> int:
    from pathlib import Path

    from server.store import audit, exports, studies
    from server.store.db import transaction

    factory = sessions(args.db)
    # The API's export rule (exports.authorize). The command line holds the database's
    # credentials, so it may do what an owner may: raw ids and the bonus table, audited.
    role = "owner"
    with transaction(factory) as session:
        study = studies.get_study(session, args.study)
        if args.table == "all":
            tables, left_out = exports.everything(study, raw_ids=args.raw_ids)
        else:
            tables, left_out = [args.table], {}
        grants = [exports.authorize(study, t, role, raw_ids=args.raw_ids) for t in tables]
        for grant in grants:
            grant.record(session, audit.command_line())
    out = Path(args.out)
    if args.table == "all":
        out.mkdir(parents=True, exist_ok=True)
    for grant in grants:
        table = grant.table
        path = out / f"{args.study}-{table}.{args.format}" if args.table == "all" else out
        with factory() as session, open(path, "w", newline="") as f:
            for chunk in exports.stream(
                session, args.study, table, args.format, raw_ids=grant.raw_ids
            ):
                f.write(chunk)
        print(f"wrote {path}{' (raw recruitment ids; audited)' if grant.raw_ids else ''}")
    for table, why in left_out.items():
        print(f"left out {table}: {why}")
    return 0


def register(sub: Subparsers) -> None:
    export = sub.add_parser("export", help="write a study's data (streamed) as CSV or JSON")
    export.add_argument("--db", default=DEFAULT_URL, help="database URL")
    export.add_argument("--study", required=True)
    export.add_argument("--format", choices=["csv", "json"], default="csv")
    export.add_argument(
        "--table",
        choices=Choices(_table_names, "all"),
        metavar="TABLE",  # else argparse lists the choices, importing the store, at once
        default="long",
        help="%(choices)s (default long: a row per trial); all writes every table into --out "
        "(the bonus table, Prolific's own ids, only with --raw-ids); bonus and --raw-ids are "
        "audited",
    )
    export.add_argument("--out", required=True, help="file (a directory with --table all)")
    export.add_argument(
        "--raw-ids",
        action="store_true",
        help="recruitment ids as recorded instead of the study's pseudonyms (audited)",
    )
    export.set_defaults(func=_cmd_export)
