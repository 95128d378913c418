"""Bots over HTTP: what they do is a function of the run's seed, not of thread timing."""

from __future__ import annotations

from sqlalchemy import select

from server.bots import run_bots
from server.store.db import make_engine, reader_factory
from server.store.models import Participant, Study, Trial

SMALL = {"trials_per_setting": 2, "conditions": [{"name": "a"}, {"name": "b"}], "seed": 11}


def _choices(db_url: str, study: str) -> dict[tuple[int, int, int, str], str | None]:
    """``(arrival, index, seed, setting) -> choice`` of a study's trials."""
    with reader_factory(make_engine(db_url))() as s:
        rows = s.execute(
            select(Participant.arrival, Trial.index, Trial.seed, Trial.setting, Trial.choice)
            .join(Participant, Trial.participant_id == Participant.id)
            .join(Study, Study.id == Participant.study_id)
            .where(Study.name == study)
        ).all()
    return {tuple(row[:4]): row[4] for row in rows}  # type: ignore[misc]


def test_bots_in_order_leave_the_same_trials_and_choices_one_or_three_at_a_time(admin, live):
    for name in ("one", "three"):  # the same study twice: the same trials at each arrival
        assert admin.post("/api/admin/studies", json={"name": name, **SMALL}).status_code == 201
    assert run_bots(live.url, "one", 6, 1, "random", seed=5)["completed"] == 6
    three = run_bots(live.url, "three", 6, 3, "random", seed=5, in_order=True)
    assert three["completed"] == 6
    one, three = _choices(live.db_url, "one"), _choices(live.db_url, "three")
    assert len(one) == 6 * 2 * 3  # six arrivals, two trials in each of three settings
    assert one == three
    assert set(one.values()) == {"yield", "pass"}  # the seed decides something
