"""Print the within-subject order table: robot order x setting order, counted over the
completers of ``tests/test_balance.py``'s within-subject run (24 completers arriving
concurrently, with declines, a screen-out and drop-outs whose places are given back).

    python -m tests.within_orders --robots 2 [--db URL]

Without ``--db`` the run uses a fresh SQLite file. The robot order is read from each
completer's stored schedule, as is the setting order (of the first robot's block; each
robot's block has the same).
"""

from __future__ import annotations

import argparse
import tempfile
from collections import Counter
from pathlib import Path

from server.clock import ManualClock
from server.study.schedule import williams_square
from tests.conftest import LiveServer
from tests.test_balance import Met, _make, within_config, within_run

INITIAL = {"highway": "H", "intersection": "I", "roundabout": "R"}


def table(robots: list[tuple[str, ...]], settings: list[tuple[str, ...]], people: list[Met]) -> str:
    """Rows: robot orders; columns: setting orders (initials); a total row and column."""
    counts = Counter((m[1], m[2]) for m in people)
    heads = ["".join(INITIAL.get(s, s) for s in order) for order in settings]
    names = [" > ".join(order) for order in robots]
    width = max(len(n) for n in [*names, "robot order", "total"])
    lines = [f"{'robot order':<{width}} | " + " ".join(f"{h:>4}" for h in heads) + " | total"]
    lines.append("-" * len(lines[0]))
    for name, r in zip(names, robots, strict=True):
        cells = [counts[(r, s)] for s in settings]
        lines.append(
            f"{name:<{width}} | " + " ".join(f"{c:>4}" for c in cells) + f" | {sum(cells):>5}"
        )
    totals = [sum(counts[(r, s)] for r in robots) for s in settings]
    lines.append("-" * len(lines[0]))
    lines.append(
        f"{'total':<{width}} | " + " ".join(f"{c:>4}" for c in totals) + f" | {sum(totals):>5}"
    )
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--robots", type=int, choices=[2, 3], default=2)
    ap.add_argument("--db", help="a database URL (default: a fresh SQLite file)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        url = args.db or f"sqlite:///{Path(tmp) / 'within.db'}"
        config = within_config(args.robots)
        clock = ManualClock()
        with LiveServer(url, clock=clock) as live:
            _make(url, config)
            held, completers = within_run(live, config, clock)
    assert config.within is not None
    robots = [tuple(config.within[i] for i in r) for r in williams_square(len(config.within))]
    settings = [tuple(config.settings[i] for i in r) for r in williams_square(len(config.settings))]
    print(f"{len(completers)} completers of a within-subject study of {', '.join(config.within)}")
    print(f"(setting orders: {', '.join(f'{v}={k}' for k, v in INITIAL.items())})\n")
    print(table(robots, settings, completers))
    left = sum(m[0] == "in-progress" for m in held)
    print(f"\nbefore the time-out, {len(held)} held a place ({left} of them left after a trial):\n")
    print(table(robots, settings, held))


if __name__ == "__main__":
    main()
