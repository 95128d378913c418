"""What a participant sees in each setting: the robot's move in the clip, and both outcomes.

Two one-trial studies per setting share a seed, so their first participants
meet the very same start; one yields and one passes. The screenshots (under
test-output/) are the ones the README describes.
"""

from __future__ import annotations

import pytest
from playwright.sync_api import expect

from server.store.db import make_engine, session_factory, transaction
from server.study.config import StudyConfig
from tests.participant_page import ParticipantPage
from tests.studies import create_open_study

FIRST = {"yield": "The autonomous car went first.", "pass": "You went first."}


def _one_trial_studies(db_url: str, setting: str) -> None:
    engine = make_engine(db_url)
    try:
        with transaction(session_factory(engine)) as session:
            for choice in FIRST:
                config = StudyConfig(
                    name=f"{setting}-{choice}", settings=[setting], trials_per_setting=1,
                    questions=[], seed=7,
                )  # fmt: skip
                create_open_study(session, config)
    finally:
        engine.dispose()


@pytest.mark.parametrize("setting", ["highway", "intersection", "roundabout"])
def test_the_robot_moves_in_the_clip_and_the_choice_decides_who_goes_first(
    site, new_page, shots, setting
):
    _one_trial_studies(site.db_url, setting)
    for choice, first in FIRST.items():
        page = new_page()
        me = ParticipantPage(page, site.url)
        me.open(f"{setting}-{choice}")
        me.consent_and_read()
        me.watch_clip(1, of=1)
        if choice == "yield":  # the same clip for both
            me.shot(shots, f"{setting}-1-end-of-clip")
        me.choose(choice)
        me.watch_outcome()
        expect(page.locator("#outcome-note")).to_have_text(first)
        me.shot(shots, f"{setting}-2-{choice}-outcome")
        assert page.errors == []
