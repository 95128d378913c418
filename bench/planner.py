"""``influence bench planner``: our Stackelberg solve against the nested-SLSQP reference.

Per scenario, both planners plan from the same sampled states in the same
run. Times are per plan (ours: the median over repeats from a fresh memory).
Plans are compared by one common evaluator: the robot's exact objective
(eq. 1 with the paper's indicator rewards, plus the planners' shared
off-road penalty) against the human's best response over a dense set of
manoeuvres (routes x 17 target speeds, no reaction delay) and constant
controls (a 5 x 5 grid of steering or lateral and longitudinal accelerations).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from tqdm import tqdm

from server import planners
from server.planners.candidates import ManeuverTables, generate
from server.planners.reference import ReferencePlanner
from server.planners.stackelberg import StackelbergPlanner, _control_bounds
from server.sim import dynamics, scenarios
from server.sim.agents import HUMAN, ROBOT
from server.sim.rollout import score_pairs
from server.sim.world import on_road


class CommonEvaluator:
    """Scores any robot action sequence ``(H, 2)`` against the human's best response."""

    def __init__(self, planner: StackelbergPlanner) -> None:
        self.planner = planner
        sc = planner.scenario
        spec = sc.human
        self.tables = ManeuverTables.of(sc, tuple(np.linspace(0.0, spec.max_speed, 17)))
        lo, hi = _control_bounds(spec)
        g0, g1 = np.linspace(lo[0], hi[0], 5), np.linspace(lo[1], hi[1], 5)
        self.constant = np.stack(np.meshgrid(g0, g1, indexing="ij"), -1).reshape(-1, 1, 2)

    def __call__(self, state: np.ndarray, actions: np.ndarray) -> float:
        pl = self.planner
        h = pl.config.horizon
        _, human = generate(pl.model, self.tables, state, h, 0)
        human_u = np.concatenate([human.controls, np.repeat(self.constant, h, axis=1)])
        xr = dynamics.rollout(state[ROBOT], actions[None], pl.model.dt, pl.model.robot)
        xh = dynamics.rollout(state[HUMAN], human_u, pl.model.dt, pl.model.human)
        pr = score_pairs(pl.model, xr, xh)
        m = int(pr.human_return[0].argmax())
        off = (~on_road(pl.model, xr[0, 1:])).sum()
        return float(pr.robot_return[0, m]) - pl.config.robot_off_road_penalty * float(off)


def run(
    states: int = 12, repeats: int = 5, seed: int = 0, progress: bool = True
) -> list[dict[str, Any]]:
    results = []
    for name in scenarios.names():
        sc = scenarios.get(name)
        ours = planners.make("stackelberg", sc)
        reference = ReferencePlanner(ours)
        evaluate = CommonEvaluator(ours)
        starts = sc.sample_initial(np.random.default_rng(seed), states)
        ours_ms, ref_ms, wins, gaps = [], [], 0, []
        for i in tqdm(range(states), desc=f"planner {name}", disable=not progress, leave=False):
            s = starts[i]
            times = []
            for r in range(repeats):
                rng = np.random.default_rng([seed, i, r])
                t0 = time.perf_counter()
                plan = ours.plan(s, ours.initial_memory(), rng)
                times.append(time.perf_counter() - t0)
            ours_ms.append(1e3 * float(np.median(times)))
            t0 = time.perf_counter()
            ref_actions = reference.plan(s)
            ref_ms.append(1e3 * (time.perf_counter() - t0))
            j_ours, j_ref = evaluate(s, plan.actions), evaluate(s, ref_actions)
            wins += j_ours >= j_ref
            gaps.append(j_ours - j_ref)
        om, rm = float(np.median(ours_ms)), float(np.median(ref_ms))
        results.append(
            {
                "scenario": name,
                "states": states,
                "ours_median_ms": round(om, 3),
                "reference_median_ms": round(rm, 1),
                "speedup": round(rm / om, 1),
                "objective_win_rate": round(wins / states, 3),
                "objective_gain_median": round(float(np.median(gaps)), 3),
            }
        )
    return results
