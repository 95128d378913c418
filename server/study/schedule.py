"""Counterbalanced trial schedules.

Method. A participant's trials come in blocks: each block presents every
road setting once (and, in a within-subject design, every condition's blocks
come together, conditions in a balanced order). Each participant who passes
the qualifying questions is given a balance row ``k`` in ``0..rows-1``
(``server/store/participants.py`` gives the row its condition's completers
and active participants hold fewest). The order of settings inside block
``b`` is row ``(k + b) mod R`` of a balanced Latin square (Williams design)
over the settings, which has ``R = n`` rows for an even number ``n`` of
settings and ``2n`` rows for an odd one. Within a condition whose rows are
held equally often, every setting then stands at every trial position
equally often, and every setting follows every other one equally often. In a
within-subject design the condition order is row ``k // R`` of a Williams
square over the conditions (``rows = R * Rc``). Each trial's seed is drawn
from ``SeedSequence([study seed, arrival, trial index])`` and stored.
"""

from __future__ import annotations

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
