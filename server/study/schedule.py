"""Counterbalanced trial schedules.

Method. A participant's trials come in blocks: each block presents every
road setting once (and, in a within-subject design, every condition's blocks
come together, conditions in a balanced order). Each participant who passes
the qualifying questions is given a balance row ``k`` in ``0..rows-1``
(``next_slot``; ``server/store/participants.py`` gives it the rows that
completers and active participants hold). The order of settings inside block
``b`` is row ``(k + b) mod R`` of a balanced Latin square (Williams design)
over the settings, which has ``R = n`` rows for an even number ``n`` of
settings and ``2n`` rows for an odd one. Where the rows are held equally
often, every setting then stands at every trial position equally often, and
every setting follows every other one equally often.

Between-subject designs: a participant's condition is the one whose places
are held fewest, and ``k`` the row held fewest within that condition, so the
rows balance inside each condition.

Within-subject designs (``within``): every participant meets every listed
condition, in the order of row ``k // R`` of a Williams square over them
(``Rc`` rows), and ``k mod R`` is the setting row: ``rows = R * Rc``, one
balance over the whole design. ``k`` is chosen in three steps: the robot
order held fewest, then the setting row held fewest over every robot order,
then (ties) the setting row held fewest within the chosen robot order. Each
choice adds to a least-held order of its own factor, whatever the other
factor, so while places are only taken the robot orders held are within one
of each other after every arrival, and so are the setting rows; a place
given back (a time-out) is among the first filled again. The participant's
condition is the robot met first (the condition of their first trial).

Each trial's seed is drawn from ``SeedSequence([study seed, arrival, trial
index])`` and stored.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from server.study.config import StudyConfig


def williams_square(n: int) -> list[list[int]]:
    """Rows of a balanced Latin square on ``0..n-1`` (``2n`` rows when ``n`` is odd)."""
    if n == 1:
        return [[0]]
    first = [0]
    lo, hi = 1, n - 1
    for i in range(1, n):
        if i % 2:
            first.append(lo)
            lo += 1
        else:
            first.append(hi)
            hi -= 1
    rows = [[(v + r) % n for v in first] for r in range(n)]
    if n % 2:
        rows += [row[::-1] for row in rows]
    return rows


def trial_seed(study_seed: int, arrival: int, index: int) -> int:
    return int(np.random.SeedSequence([study_seed, arrival, index]).generate_state(1)[0])


def balance_rows(config: StudyConfig) -> int:
    """How many balance rows a study's design has (see the module's method)."""
    rows = len(williams_square(len(config.settings)))
    if config.within:
        rows *= len(williams_square(len(config.within)))
    return rows


def next_slot(
    config: StudyConfig,
    conditions: Sequence[str],
    holders: Mapping[tuple[str, int | None], int],
) -> tuple[str, int]:
    """The condition and balance row the next participant gets (see the module's method).

    ``conditions``: those with room, in the study's order; ``holders[(condition, row)]``:
    the places held. Between subjects: the condition held fewest (ties: the first listed),
    and in it the row held fewest (ties: the lowest). Within subjects the rows are counted
    whatever the condition, and the condition returned is the robot the row meets first.
    """
    if config.within:
        return _within_slot(config, holders)
    rows = balance_rows(config)
    totals = {c: sum(n for (name, _), n in holders.items() if name == c) for c in conditions}
    condition = min(conditions, key=lambda c: (totals[c], conditions.index(c)))
    return condition, min(range(rows), key=lambda r: (holders.get((condition, r), 0), r))


def _within_slot(
    config: StudyConfig, holders: Mapping[tuple[str, int | None], int]
) -> tuple[str, int]:
    """A within-subject design's next row ``o * R + s``: the robot order ``o`` held fewest
    (ties: the lowest), then the setting row ``s`` held fewest over all robot orders, then
    within ``o``; ties the first at or after row ``o mod R``, cyclically, so that the
    robot orders take the setting rows in turn, as the cells of a Latin square do, rather
    than all from row 0 (which leaves some robot orders with few setting orders). Rows
    beyond the design (an older version's larger one) are not counted."""
    assert config.within is not None
    orders = williams_square(len(config.within))
    r = len(williams_square(len(config.settings)))
    held = np.zeros((len(orders), r), dtype=np.int64)  # (robot orders, setting rows)
    for (_, row), n in holders.items():
        if row is not None and 0 <= row < held.size:
            held.flat[row] += n
    per_order, per_setting = held.sum(axis=1), held.sum(axis=0)
    o = min(range(len(orders)), key=lambda i: (per_order[i], i))
    s = min(range(r), key=lambda j: (per_setting[j], held[o, j], (j - o) % r))
    return config.within[orders[o][0]], o * r + s


def build_schedule(
    config: StudyConfig, arrival: int, condition: str, row: int
) -> list[dict[str, Any]]:
    """The participant's trials in order: setting, condition, interaction number, seed."""
    settings = config.settings
    square = williams_square(len(settings))
    if config.within:
        corder = williams_square(len(config.within))
        conditions = [config.within[i] for i in corder[(row // len(square)) % len(corder)]]
    else:
        conditions = [condition]
    trials: list[dict[str, Any]] = []
    for cond in conditions:
        seen = dict.fromkeys(settings, 0)
        for block in range(config.trials_per_setting):
            for s in square[(row + block) % len(square)]:
                setting = settings[s]
                seen[setting] += 1
                trials.append({"setting": setting, "condition": cond, "interaction": seen[setting]})
    checks = config.attention_checks
    if checks is not None:
        check = {
            "setting": checks.setting or settings[0],
            "condition": conditions[0],
            "interaction": 0,  # not one of the setting's interactions
            "attention": True,
            "answer": checks.answer,
        }
        for position in sorted(attention_positions(config)):
            trials.insert(position, dict(check))
    for index, trial in enumerate(trials):
        trial["index"] = index
        trial["seed"] = trial_seed(config.seed, arrival, index)
    return trials


def attention_positions(config: StudyConfig) -> list[int]:
    """Where the attention checks stand in a schedule (0-based): as configured, else spread
    evenly, never first or last."""
    checks = config.attention_checks
    if checks is None:
        return []
    if checks.positions is not None:
        return list(checks.positions)
    n, k = config.trials, checks.count
    return sorted({min(n - 2, max(1, round((i + 1) * n / (k + 1)))) for i in range(k)})
