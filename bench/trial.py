"""``influence bench trial``: the CPU one online trial costs, today's path beside the
baseline it replaced, measured in one run.

A trial is its clip and the outcome of both choices (``precompute.simulate_trial``).
The baseline plans the two outcomes one after the other (``run_outcome`` twice, as the
server did before issue 29); today's path plans them together (``run_outcomes``). Both
run on the same specs, every planner and setting, and every outcome is checked equal,
so the ratio is the saving at unchanged numbers.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from server.study.config import ConditionConfig
from server.study.trial import CHOICES, TrialSpec, run_clip, run_outcome, run_outcomes

PLANNERS = ("stackelberg", "noise", "state-entropy", "belief-entropy")
SETTINGS = ("highway", "intersection", "roundabout")


def _cpu(fn: Callable[[], Any]) -> tuple[float, Any]:
    t0 = time.process_time()
    out = fn()
    return time.process_time() - t0, out


def _one_by_one(spec: TrialSpec, clip: Any) -> dict[str, Any]:
    """The baseline: each choice's outcome planned on its own."""
    return {choice: run_outcome(spec, clip, choice) for choice in CHOICES}


def run(seeds: int = 5, progress: bool = True) -> list[dict[str, Any]]:
    """One row per planner: CPU ms per trial, baseline and today's, and their ratio."""
    from tqdm import tqdm

    rows = []
    total = len(PLANNERS) * len(SETTINGS) * seeds
    with tqdm(total=total, unit="trial", desc="bench trial", disable=not progress) as bar:
        for planner in PLANNERS:
            params = dict(ConditionConfig(name="c", planner=planner).params)
            base = now = clips = 0.0
            for setting in SETTINGS:
                for seed in range(seeds):
                    spec = TrialSpec(setting, planner, params, seed, None)
                    c, clip = _cpu(lambda spec=spec: run_clip(spec))
                    b, alone = _cpu(lambda s=spec, k=clip: _one_by_one(s, k))
                    n, together = _cpu(lambda s=spec, k=clip: run_outcomes(s, k))
                    for x in CHOICES:
                        if not np.array_equal(alone[x].states, together[x].states):
                            raise AssertionError(f"{planner} {setting} seed {seed}: {x} differs")
                    clips, base, now = clips + c, base + b, now + n
                    bar.update(1)
            k = len(SETTINGS) * seeds
            rows.append({
                "planner": planner,
                "trials": k,
                "baseline_ms_per_trial": round(1000 * (clips + base) / k, 1),
                "ms_per_trial": round(1000 * (clips + now) / k, 1),
                "ratio": round((clips + now) / (clips + base), 3),
                "outcomes_equal": True,
            })  # fmt: skip
    return rows
