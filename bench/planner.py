"""``influence bench planner``: our Stackelberg solve against the nested-SLSQP reference.

Per scenario, both planners plan from the same states in the same run. A
state is taken from a trial's contested course (the clip, then the "pass"
outcome): the first state from the choice point on at which the robot's plan
changes the human's best response (from what it would do with the robot out
of the way), so the conflict lies inside the planning look-ahead and the
nested problem is a real game. (At the roundabout's choice point the cars
are still about 31 m apart, beyond the 3 s look-ahead, and no plan there
changes the response.) ``interacting`` is the share of starts for which such
a state exists; a start without one is timed at its choice point. Both plan
with the paper's rewards. Times are per plan (ours: the median over repeats from a
fresh memory).
Plans are compared by one common evaluator in the model both planners solve:
the robot's objective (eq. 1 with the paper's indicator rewards, contact
with the planners' safety margin, plus their shared off-road penalty)
against the human's best response, after the planners' reaction time, over
a dense set of manoeuvres (routes x 17 target speeds) and constant controls
(a 5 x 5 grid of steering or lateral and longitudinal accelerations).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from tqdm import tqdm

from server import planners
from server.planners.candidates import ManeuverTables, generate
from server.planners.config import PlannerConfig
from server.planners.reference import ReferencePlanner
from server.planners.stackelberg import StackelbergPlanner, _control_bounds
from server.sim import dynamics, kernels, scenarios
from server.sim.agents import HUMAN, ROBOT
from server.sim.rollout import score_pairs
from server.sim.world import on_road
from server.study.trial import TrialSpec, run_clip, run_outcome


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

    def response(self, state: np.ndarray, actions: np.ndarray) -> tuple[int, Any, np.ndarray]:
        """The human's best response (index, pair scores, robot states) to robot actions."""
        pl = self.planner
        h = pl.config.horizon
        _, human = generate(pl.model, self.tables, state, h, pl.human_delay)
        constant = np.repeat(self.constant, h, axis=1)
        constant[:, : pl.human_delay] = 0.0  # it keeps its course for its reaction time
        human_u = np.concatenate([human.controls, constant])
        xr = dynamics.rollout(state[ROBOT], actions[None], pl.model.dt, pl.model.robot)
        xh = dynamics.rollout(state[HUMAN], human_u, pl.model.dt, pl.model.human)
        pr = score_pairs(pl.model, xr, xh, pl.config.collision_margin)
        return int(pr.human_return[0].argmax()), pr, xr

    def __call__(self, state: np.ndarray, actions: np.ndarray) -> float:
        pl = self.planner
        m, pr, xr = self.response(state, actions)
        off = (~on_road(pl.model, xr[0, 1:])).sum()
        return float(pr.robot_return[0, m]) - pl.config.robot_off_road_penalty * float(off)

    def interacting(self, state: np.ndarray, actions: np.ndarray) -> bool:
        """Whether the plan changes the human's best response from its response to no robot."""
        away = np.array(state, dtype=float)
        away[ROBOT, :2] = -1000.0  # the robot parked far off the map
        return self.response(state, actions)[0] != self.response(away, actions)[0]


def interacting_state(
    name: str, seed: int, planner: StackelbergPlanner, evaluate: CommonEvaluator
) -> tuple[np.ndarray, bool]:
    """The first state of the contested course whose plan changes the human's response."""
    spec = TrialSpec(name, "stackelberg", {}, seed, None)
    clip = run_clip(spec)
    course = run_outcome(spec, clip, "pass").states[planner.scenario.clip_steps :]
    for s in course[:: planner.stride]:
        plan = planner.plan(s, planner.initial_memory(), np.random.default_rng(seed))
        if evaluate.interacting(s, plan.actions):
            return s, True
    return course[0], False


def run(
    states: int = 12, repeats: int = 5, seed: int = 0, progress: bool = True
) -> list[dict[str, Any]]:
    kernels.warm()  # numba's cache loaded (or compiled) before anything is timed
    results = []
    for name in scenarios.names():
        sc = scenarios.get(name)
        ours = planners.make("stackelberg", sc, PlannerConfig(rewards="paper"))
        reference = ReferencePlanner(ours)
        evaluate = CommonEvaluator(ours)
        found = [interacting_state(name, seed * 10_000 + i, ours, evaluate) for i in range(states)]
        interacting = sum(ok for _, ok in found)
        ours_ms, ref_ms, wins, gaps = [], [], 0, []
        for i in tqdm(range(states), desc=f"planner {name}", disable=not progress, leave=False):
            s = found[i][0]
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
                "interacting": round(interacting / states, 3),
                "ours_median_ms": round(om, 3),
                "reference_median_ms": round(rm, 1),
                "speedup": round(rm / om, 1),
                "objective_win_rate": round(wins / states, 3),
                "objective_gain_median": round(float(np.median(gaps)), 3),
            }
        )
    return results
