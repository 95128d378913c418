"""``influence bench trial``: the CPU online trials cost, today's paths beside the
baseline they replaced, measured in one run on the same trials.

A trial is its clip and the outcome of both choices. The baseline is the path before
issue 29: one trial at a time, each outcome planned alone (``precompute.simulate_trial``),
in numpy (``kernels.numpy_reference``: the hot loops not compiled).
Two rows of today's:

- ``per_trial``, per planner: one trial at a time, both outcomes planned together
  (``run_clip`` and ``run_outcomes``), CPU ms a trial beside the baseline's;
- ``lockstep``, per planner and number of trials waiting at once (1, 10, 50, 200,
  spread over the three settings as a study's are): all of them in one
  ``run_trials`` call, as the server's simulation workers take them, in trials per
  second of one core beside the baseline's on the same trials.

Every outcome of today's paths is compared with the baseline's; ``mismatches`` counts
the ones that differ in any state (0: the saving is at unchanged numbers).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from server.sim import kernels
from server.study.config import ConditionConfig
from server.study.precompute import SimulatedTrial, simulate_trial
from server.study.trial import CHOICES, TrialSpec, run_clip, run_outcomes, run_trials

PLANNERS = ("stackelberg", "noise", "state-entropy", "belief-entropy")
SETTINGS = ("highway", "intersection", "roundabout")
WAITING = (1, 10, 50, 200)
LOCKSTEP_PLANNERS = ("stackelberg", "belief-entropy")  # the cheapest and the costliest


def _cpu(fn: Callable[[], Any]) -> tuple[float, Any]:
    t0 = time.process_time()
    out = fn()
    return time.process_time() - t0, out


def _baseline(specs: Sequence[TrialSpec]) -> list[SimulatedTrial]:
    """The trials as the code before issue 29 simulated them: one at a time, in numpy."""
    with kernels.numpy_reference():
        return [simulate_trial(s) for s in specs]


def _differ(a: SimulatedTrial, b: SimulatedTrial) -> int:
    """How many of the two trials' clip and outcomes differ in any state."""
    (clip_a, out_a), (clip_b, out_b) = a, b
    return int(not np.array_equal(clip_a.states, clip_b.states)) + sum(
        not np.array_equal(out_a[c].states, out_b[c].states) for c in CHOICES
    )


def _specs(planner: str, n: int, first_seed: int = 0) -> list[TrialSpec]:
    params = dict(ConditionConfig(name="c", planner=planner).params)
    return [
        TrialSpec(SETTINGS[i % len(SETTINGS)], planner, params, first_seed + i, None)
        for i in range(n)
    ]


def per_trial(seeds: int = 5, bar: Any = None) -> list[dict[str, Any]]:
    """One row per planner: CPU ms per trial, baseline and today's, and their ratio."""
    rows = []
    for planner in PLANNERS:
        base = now = 0.0
        mismatches = 0
        specs = _specs(planner, len(SETTINGS) * seeds)
        for spec in specs:
            b, before = _cpu(lambda s=spec: _baseline([s])[0])
            n, together = _cpu(lambda s=spec: (c := run_clip(s), run_outcomes(s, c)))
            mismatches += _differ(before, together)
            base, now = base + b, now + n
            if bar is not None:
                bar.update(1)
        rows.append({
            "planner": planner,
            "trials": len(specs),
            "baseline_ms_per_trial": round(1000 * base / len(specs), 1),
            "ms_per_trial": round(1000 * now / len(specs), 1),
            "ratio": round(now / base, 3),
            "mismatches": mismatches,
        })  # fmt: skip
    return rows


def lockstep(
    waiting: Sequence[int] = WAITING,
    planners: Sequence[str] = LOCKSTEP_PLANNERS,
    bar: Any = None,
) -> list[dict[str, Any]]:
    """One row per planner and number of trials waiting: trials/s per core, lockstep
    (one ``run_trials`` call) beside the baseline (one trial at a time)."""
    rows = []
    for planner in planners:
        for n in waiting:
            specs = _specs(planner, n, first_seed=1000 * n)
            base, before = _cpu(lambda s=specs: _baseline(s))
            now, batched = _cpu(lambda s=specs: run_trials(s))
            if bar is not None:
                bar.update(2 * n)
            rows.append({
                "planner": planner,
                "waiting": n,
                "baseline_trials_per_core_s": round(n / base, 2),
                "trials_per_core_s": round(n / now, 2),
                "baseline_ms_per_trial": round(1000 * base / n, 1),
                "ms_per_trial": round(1000 * now / n, 1),
                "ratio": round(now / base, 3),
                "mismatches": sum(_differ(a, b) for a, b in zip(before, batched, strict=True)),
            })  # fmt: skip
    return rows


def run(
    seeds: int = 5,
    waiting: Sequence[int] = WAITING,
    planners: Sequence[str] = LOCKSTEP_PLANNERS,
    progress: bool = True,
) -> dict[str, Any]:
    """Both tables (see the module's docstring)."""
    from tqdm import tqdm

    kernels.warm()  # numba's cache loaded (or compiled) before anything is timed
    total = len(PLANNERS) * len(SETTINGS) * seeds + 2 * len(planners) * sum(waiting)
    with tqdm(total=total, unit="trial", desc="bench trial", disable=not progress) as bar:
        rows = per_trial(seeds, bar)
        batched = lockstep(waiting, planners, bar)
    return {
        "per_trial": rows,
        "lockstep": batched,
        "mismatches": sum(r["mismatches"] for r in rows + batched),
    }
