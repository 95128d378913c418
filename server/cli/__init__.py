"""The ``influence`` command line: one module per command family, each with the
``register(subparsers)`` that declares its commands next to their handlers."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from server import __version__
from server.cli import accounts, analysis, bench, bots, export, serve, simulation, studies
from server.cli.common import DEFAULT_URL

__all__ = ["DEFAULT_URL", "build_parser", "main"]

# In the order ``influence --help`` lists them: serving, experimenters' tools, analysis,
# the model without participants, benchmarks.
FAMILIES = (serve, accounts, studies, export, bots, analysis, simulation, bench)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="influence",
        description="Study how robots influence people over long-term, repeated interaction.",
    )
    parser.add_argument("--version", action="version", version=f"influence-study {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for family in FAMILIES:
        family.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from server.sim import allocator

    allocator.tune()  # before any worker forks: they inherit it
    try:
        return int(args.func(args) or 0)
    except Exception as exc:
        from server.store.errors import StoreError

        # A user's error (a study that does not exist, a bad value, a missing file) is
        # one line and exit 2; anything else is a bug and keeps its traceback.
        if isinstance(exc, StoreError | ValueError | FileNotFoundError):
            print(f"error: {exc}", file=sys.stderr)
            return 2
        raise
