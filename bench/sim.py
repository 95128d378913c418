"""``influence bench sim``: batched joint steps per second against an object-per-car baseline.

A joint step is one world advanced by one step: both cars stepped, the exact
collision test, the human's on-road test and both rewards. Both sides run
the highway with the same random controls in the same process.
"""

from __future__ import annotations

import os
import platform
import time
from typing import Any

import numpy as np

from bench.object_sim import run_worlds
from server.sim import scenarios
from server.sim.agents import HUMAN, ROBOT
from server.sim.scenarios.base import Scenario
from server.sim.world import evaluate, step_worlds


def _controls(rng: np.random.Generator, n: int, steps: int) -> np.ndarray:
    """(n, steps, 2, 2) random controls spanning the bounds (steer, accel)."""
    u = np.empty((n, steps, 2, 2))
    u[..., 0] = rng.uniform(-0.3, 0.3, size=(n, steps, 2))
    u[..., 1] = rng.uniform(-2.0, 2.0, size=(n, steps, 2))
    return u


def batched(
    scenario: Scenario, start: np.ndarray, controls: np.ndarray
) -> tuple[np.ndarray, np.ndarray, float]:
    """Run worlds ``(B, 2, 4)`` under step-major ``(T, B, 2, 2)`` controls.

    Returns total rewards ``(B, 2)``, final states ``(B, 2, 4)`` and seconds.
    """
    steps = controls.shape[0]
    states = start.copy()
    totals = np.zeros((start.shape[0], 2))
    t0 = time.perf_counter()
    for t in range(steps):
        states = step_worlds(scenario, states, controls[t])
        ev = evaluate(scenario, states[:, ROBOT], states[:, HUMAN])
        totals[:, 0] += ev.robot_reward
        totals[:, 1] += ev.human_reward
    return totals, states, time.perf_counter() - t0


def run(
    batch: int = 8192, steps: int = 100, baseline_worlds: int = 200, seed: int = 0, repeats: int = 3
) -> dict[str, Any]:
    """Measure both simulators on the same worlds; each figure is the best of ``repeats``."""
    sc = scenarios.get("highway")
    rng = np.random.default_rng(seed)
    start = sc.sample_initial(rng, batch)
    controls = _controls(rng, batch, steps)

    step_major = np.ascontiguousarray(controls.transpose(1, 0, 2, 3))
    batched(sc, start[:64], step_major[:, :64])  # warm-up: imports, caches
    seconds = np.inf
    for _ in range(repeats):
        totals, finals, elapsed = batched(sc, start, step_major)
        seconds = min(seconds, elapsed)

    n = min(baseline_worlds, batch)
    ctrl_list = [
        [(tuple(controls[w, t, ROBOT]), tuple(controls[w, t, HUMAN])) for t in range(steps)]
        for w in range(n)
    ]
    base_seconds = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        base_totals, base_finals = run_worlds(sc, start[:n].tolist(), ctrl_list)
        base_seconds = min(base_seconds, time.perf_counter() - t0)

    state_diff = float(np.max(np.abs(np.asarray(base_finals) - finals[:n].reshape(n, 8))))
    return_diff = float(np.max(np.abs(np.asarray(base_totals) - totals[:n])))
    ours = batch * steps / seconds
    base = n * steps / base_seconds
    return {
        "scenario": sc.name,
        "batch": batch,
        "steps": steps,
        "batched_joint_steps_per_s": round(ours),
        "baseline_worlds": n,
        "baseline_joint_steps_per_s": round(base),
        "ratio": round(ours / base, 1),
        # The two simulators compute the same numbers (up to rounding):
        "max_abs_final_state_diff_vs_baseline": state_diff,
        "max_abs_return_diff_vs_baseline": return_diff,
        "cpu_count": os.cpu_count(),
        "python": platform.python_version(),
        "numpy": np.__version__,
    }
