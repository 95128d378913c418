"""Study configuration: defaults are the paper's online study; errors name their fields."""

import itertools

import pytest
from pydantic import ValidationError

from server.study.config import StudyConfig, validation_errors
from server.study.schedule import build_schedule, williams_square


def test_defaults_are_the_papers_online_study():
    c = StudyConfig(name="paper")
    assert c.settings == ["highway", "intersection", "roundabout"] and c.trials_per_setting == 12
    assert c.trials == 36
    assert [(k.name, k.planner) for k in c.conditions] == [("stackelberg", "stackelberg")]


def test_every_error_is_named_with_its_field():
    bad = {
        "name": "has spaces",
        "settings": ["highway", "motorway"],
        "trials_per_setting": 0,
        "conditions": [{"name": "a", "planner": "greedy"}, {"name": "b", "params": {"horizn": 3}}],
        "questions": [{"id": "q", "text": "?", "options": ["x", "y"], "answer": "z"}],
        "colour": "red",
    }
    with pytest.raises(ValidationError) as info:
        StudyConfig.model_validate(bad)
    errors = {e["field"]: e["message"] for e in validation_errors(info.value)}
    assert "String should match pattern" in errors["name"]
    assert "unknown setting(s) motorway" in errors["settings"]
    assert "greater than or equal to 1" in errors["trials_per_setting"]
    assert "unknown planner 'greedy'" in errors["conditions.0.planner"]
    assert "unknown planner parameters: horizn" in errors["conditions.1.params"]
    assert "answer 'z' is not one of its options" in errors["questions.0"]
    assert "Extra inputs are not permitted" in errors["colour"]


def test_within_subject_orders_are_balanced():
    c = StudyConfig(
        name="drone",
        settings=["drone"],
        trials_per_setting=25,
        conditions=[{"name": "stackelberg"}, {"name": "belief", "planner": "belief-entropy"}],
        within=["stackelberg", "belief"],
    )
    assert c.trials == 50
    orders = [
        [t["condition"] for t in build_schedule(c, arrival, "stackelberg", arrival)[::25]]
        for arrival in range(4)
    ]
    assert orders == [["stackelberg", "belief"], ["belief", "stackelberg"]] * 2
    sched = build_schedule(c, 0, "stackelberg", 0)
    assert [t["interaction"] for t in sched] == list(range(1, 26)) * 2
    with pytest.raises(ValidationError, match="not among the conditions"):
        StudyConfig(name="x", within=["stackelberg", "noise"])


@pytest.mark.parametrize("n", [2, 3, 4, 5])
def test_williams_squares_are_balanced_latin_squares(n):
    rows = williams_square(n)
    assert len(rows) == (n if n % 2 == 0 else 2 * n)
    for col in range(n):
        counts = [sum(r[col] == v for r in rows) for v in range(n)]
        assert len(set(counts)) == 1
    follows = {}
    for r in rows:
        for a, b in itertools.pairwise(r):
            follows[(a, b)] = follows.get((a, b), 0) + 1
    assert len(follows) == n * (n - 1) and len(set(follows.values())) == 1


def test_a_motion_tracker_is_for_a_walking_person_in_person():
    drone = {"name": "walk", "mode": "in-person", "settings": ["drone"]}
    assert StudyConfig(**drone, in_person={"tracker": True}).in_person.tracker
    assert StudyConfig(**drone).in_person.tracker is False  # off unless a study asks for it
    with pytest.raises(ValidationError, match="the person drives a car"):
        StudyConfig(**{**drone, "settings": ["drone", "highway"]}, in_person={"tracker": True})
    with pytest.raises(ValidationError, match="for in-person studies"):
        StudyConfig(name="online", settings=["drone"], in_person={"tracker": True})
