"""The live robot as the planning processes run it: the closed loop's numbers, exactly.

Robots alike that wait together are planned in one call, a drive that ends
early has had one plan too many, and a drive whose process died is planned
again from its states: each must come out as one ``Replanning`` policy
stepping alone would, control by control and in its memory after the drive.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from server import planners
from server.planners.policy import Replanning
from server.realtime import planning
from server.sim import scenarios, world
from server.study.trial import TrialSpec

HIGHWAY = scenarios.get("highway")
STEPS = 8


def _alone(spec: TrialSpec, states: list[np.ndarray]) -> tuple[list[np.ndarray], dict]:
    """The controls and memory after of the robot as a live drive ran it before: one policy."""
    planner = spec.planner_for(HIGHWAY)
    memory = planner.begin_interaction(spec.memory)
    policy = Replanning(planner, [memory], [planners.restore_rng(memory, spec.seed)], stride=1)
    us = [policy.act(s[None], k)[0][0].copy() for k, s in enumerate(states[:-1])]
    return us, planner.end_interaction(policy.memories[0], np.asarray(states))


def _states(seed: int) -> list[np.ndarray]:
    """A drive's states with the robot cruising and the human accelerating."""
    s = HIGHWAY.sample_initial(np.random.default_rng(seed))
    out = [s]
    for _ in range(STEPS):
        s = world.step_worlds(HIGHWAY, s, np.array([[0.0, 0.0], [0.0, 1.0]]))
        out.append(s)
    return out


@pytest.mark.parametrize("name", planners.names())
def test_robots_planned_together_in_one_call_get_what_each_gets_alone(name):
    specs = [TrialSpec("highway", name, {}, seed, None) for seed in (3, 4, 5)]
    drives = [_states(spec.seed) for spec in specs]
    keys = [f"drive-{i}" for i in range(len(specs))]
    for key, spec in zip(keys, specs, strict=True):
        planning._open(key, spec, spec.seed)
    together = []
    for k in range(STEPS):
        calls = [(planning._act, (key, d[k], k)) for key, d in zip(keys, drives, strict=True)]
        replies = planning._answer(calls)
        assert all(ok for ok, _ in replies)
        together.append([u for _, u in replies])
    for i, (key, spec, states) in enumerate(zip(keys, specs, drives, strict=True)):
        us, memory = _alone(spec, states)
        np.testing.assert_array_equal(np.asarray([t[i] for t in together]), np.asarray(us))
        assert json.dumps(planning._end(key, states)) == json.dumps(memory)


def test_a_drive_cut_after_a_plan_ahead_and_a_drive_planned_again_end_as_the_steps_taken():
    spec = TrialSpec("highway", "stackelberg", {}, 9, None)
    states = _states(9)
    taken = states[:5]  # four steps taken; the plan for the fifth was already asked for
    planning._open("cut", spec, spec.seed)
    for k, s in enumerate(taken):
        planning._act("cut", s, k)
    _, memory = _alone(spec, taken)
    assert json.dumps(planning._end("cut", taken)) == json.dumps(memory)
    assert json.dumps(planning.memory_after(spec, spec.seed, taken)) == json.dumps(memory)
