"""Study configuration: defaults are the paper's online study; errors name their fields."""

import itertools
import random
from collections import Counter

import pytest
from pydantic import ValidationError

from server.study.config import StudyConfig, validation_errors
from server.study.schedule import balance_rows, build_schedule, next_slot, williams_square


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


def _within_margins(config, held):
    """Places held per robot order and per setting row, read from the schedules' rows."""
    r = len(williams_square(len(config.settings)))
    orders = [0] * len(williams_square(len(config.within)))
    settings = [0] * r
    for (_, row), n in held.items():
        orders[row // r] += n
        settings[row % r] += n
    return orders, settings


WITHIN_ROBOTS = ["stack", "noise", "belief", "state"]


@pytest.mark.parametrize(("robots", "settings"), [(2, 1), (2, 3), (3, 2), (3, 3), (4, 2)])
def test_within_subject_slots_keep_robot_and_setting_orders_within_one_after_every_arrival(
    robots, settings
):
    names = WITHIN_ROBOTS[:robots]
    c = StudyConfig(
        name="w",
        settings=["highway", "intersection", "roundabout"][:settings],
        trials_per_setting=1,
        conditions=[{"name": n} for n in names],
        within=names,
    )
    held: dict = {}
    rng = random.Random(robots * 10 + settings)
    for arrival in range(60):
        condition, row = next_slot(c, names, held)
        schedule = build_schedule(c, arrival, condition, row)
        assert schedule[0]["condition"] == condition  # the condition: the robot met first
        held[(condition, row)] = held.get((condition, row), 0) + 1
        orders, rows = _within_margins(c, held)
        assert max(orders) - min(orders) <= 1, (arrival, orders)
        assert max(rows) - min(rows) <= 1, (arrival, rows)
    # Drop-outs give places back at random; as many newcomers then fill the design again.
    for _ in range(3):
        gone = rng.sample([slot for slot, n in held.items() for _ in range(n)], 7)
        for slot in gone:
            held[slot] -= 1
        for _ in range(7):
            slot = next_slot(c, names, held)
            held[slot] = held.get(slot, 0) + 1
        orders, rows = _within_margins(c, held)
        assert max(orders) - min(orders) <= 1 and max(rows) - min(rows) <= 1, (orders, rows)


@pytest.mark.parametrize("robots", [2, 3])
def test_within_subject_slots_fill_every_cell_of_the_design_before_any_twice(robots):
    names = WITHIN_ROBOTS[:robots]
    c = StudyConfig(name="w", trials_per_setting=1, conditions=[{"name": n} for n in names],
                    within=names)  # fmt: skip
    held: dict = {}
    for _ in range(balance_rows(c)):  # (2 or 6 robot orders) x 6 setting rows
        slot = next_slot(c, names, held)
        held[slot] = held.get(slot, 0) + 1
    assert sorted(row for _, row in held) == list(range(balance_rows(c)))
    assert set(held.values()) == {1}
    firsts = Counter(name for name, _ in held)
    assert sorted(firsts) == sorted(names) and len(set(firsts.values())) == 1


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
