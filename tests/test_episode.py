"""The one episode record every kind of trial is stored from."""

import numpy as np
import pytest

from server.humans.experiment import run_group
from server.sim.episode import Episode
from server.sim.outcome import measure
from server.sim.scenarios import get
from server.study.config import ConditionConfig
from server.study.trial import (
    TrialSpec,
    run_clip,
    run_clips,
    run_outcome,
    run_outcomes,
    run_trials,
)

PLANNERS = ("stackelberg", "noise", "state-entropy", "belief-entropy", "belief-entropy-authors")

SC = get("intersection")


def test_an_online_outcome_records_clip_and_rest_as_one_episode_of_the_whole_interaction():
    spec = TrialSpec("intersection", "stackelberg", {}, 5, None)
    clip = run_clip(spec)
    out = run_outcome(spec, clip, "pass")
    assert out.states.shape == (SC.steps + 1, 2, 4)
    assert out.controls.shape == (SC.steps, 2, 2)
    np.testing.assert_array_equal(out.states[: SC.clip_steps + 1], clip.states)
    np.testing.assert_array_equal(out.controls[: SC.clip_steps], clip.controls)
    # The metrics are those of the recorded states, the points the human's return in
    # reward-seconds, and a person keeps no simulated memory.
    record = measure(SC, out.states[None]).records()[0]
    assert out.metrics == record
    assert out.points == round(record["human_return"] * SC.dt, 1)
    assert out.human_memory_after is None and out.stored_memory == out.robot_memory_after
    assert out.robot_memory_before is None and out.robot_memory_after["interactions"] == 1


def test_a_simulated_interaction_keeps_its_humans_memory_beside_the_planners():
    first = run_group("stackelberg", ["memory"], 2, 3, setting="intersection")[0][1]
    ep = first.episode(SC)
    assert ep.stored_memory == {"robot": first.robot_memory, "human": first.human_memory}
    again = Episode.measured(SC, ep.states, ep.controls)
    assert again.metrics["first"] == first.metrics["first"]
    assert again.points == ep.points


@pytest.mark.parametrize("planner", PLANNERS)
def test_both_outcomes_planned_together_are_each_the_outcome_planned_alone(planner):
    # The server simulates a trial's two outcomes in one batch (``run_outcomes``); a stored
    # trial is replayed one outcome at a time (``run_outcome``): they must agree exactly.
    params = dict(ConditionConfig(name="c", planner=planner).params)
    for setting in ("highway", "intersection", "roundabout"):
        for seed in (0, 7):
            spec = TrialSpec(setting, planner, params, seed, None)
            clip = run_clip(spec)
            together = run_outcomes(spec, clip)
            assert list(together) == ["yield", "pass"]
            for choice, got in together.items():
                alone = run_outcome(spec, clip, choice)
                assert np.array_equal(got.states, alone.states), (setting, seed, choice)
                assert np.array_equal(got.controls, alone.controls)
                assert (got.points, got.metrics) == (alone.points, alone.metrics)
                assert got.robot_memory_after == alone.robot_memory_after
    with pytest.raises(ValueError, match="choice must be one of"):
        run_outcomes(spec, clip, ("wait",))


def test_trials_of_many_participants_run_in_lockstep_are_each_the_trial_run_alone():
    # The server's workers simulate every trial waiting at once (``run_trials``): alike
    # trials share each planning call. Mixed settings and planners, first meetings and
    # carried-over memories (State Entropy's buffer), each must equal the trial alone.
    specs = []
    for planner in ("stackelberg", "state-entropy"):
        params = dict(ConditionConfig(name="c", planner=planner).params)
        for setting in ("highway", "roundabout"):
            first = TrialSpec(setting, planner, params, 3, None)
            carried = run_outcomes(first, run_clip(first))["pass"].robot_memory_after
            specs += [first, TrialSpec(setting, planner, params, 4, carried)]
            specs += [TrialSpec(setting, planner, params, seed, None) for seed in (5, 6)]
    batched = run_trials(specs[::-1])[::-1]  # the order given is the order returned
    for spec, (clip, outcomes) in zip(specs, batched, strict=True):
        alone_clip = run_clip(spec)
        assert np.array_equal(clip.states, alone_clip.states), spec
        assert clip.memory == alone_clip.memory
        for choice, alone in run_outcomes(spec, alone_clip).items():
            assert np.array_equal(outcomes[choice].states, alone.states), (spec, choice)
            assert outcomes[choice].robot_memory_after == alone.robot_memory_after


def test_a_lockstep_batch_of_clips_refuses_trials_of_different_planners():
    a = TrialSpec("highway", "stackelberg", {}, 0, None)
    with pytest.raises(ValueError, match="share setting, planner and params"):
        run_clips([a, TrialSpec("highway", "noise", {}, 0, None)])
    with pytest.raises(ValueError, match="at least one trial"):
        run_clips([])
