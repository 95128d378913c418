"""The one episode record every kind of trial is stored from."""

import numpy as np

from server.humans.experiment import run_group
from server.sim.episode import Episode
from server.sim.outcome import measure
from server.sim.scenarios import get
from server.study.trial import TrialSpec, run_clip, run_outcome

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
