"""A study's configuration is stored once, in its versions, and each participant is
governed by the version they started on: time-outs too."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta

from sqlalchemy import inspect, update

from server.store.db import make_engine, migrate, session_factory, transaction
from server.store.models import Participant
from server.store.participants import release_timed_out, start
from server.store.studies import get_study, study_config, update_study
from server.study.config import StudyConfig
from tests.studies import create_open_study


def test_the_configuration_lives_only_in_the_versions(db_url):
    migrate(db_url)
    engine = make_engine(db_url)
    columns = {t: {c["name"] for c in inspect(engine).get_columns(t)} for t in
               ("studies", "conditions", "study_versions")}  # fmt: skip
    engine.dispose()
    assert "config" not in columns["studies"] and "seed" not in columns["studies"]
    assert not {"planner", "params"} & columns["conditions"]
    assert "config" in columns["study_versions"]


def test_a_participant_times_out_by_the_version_they_started_on(db_url):
    migrate(db_url)
    sessions = session_factory(make_engine(db_url))
    with transaction(sessions) as s:
        create_open_study(s, StudyConfig(name="v", timeout_minutes=30))
    early, _ = start(sessions, "v", {"PROLIFIC_PID": "early"})
    with transaction(sessions) as s:  # someone has started: the change is version 2
        update_study(s, "v", StudyConfig(name="v", timeout_minutes=5))
    late, _ = start(sessions, "v", {"PROLIFIC_PID": "late"})
    assert (early.study_version, late.study_version) == (1, 2)
    now = datetime.now(UTC) + timedelta(minutes=1)
    with transaction(sessions) as s:
        # Both consented and then idle for 10 minutes: past version 2's 5, within 1's 30.
        s.execute(update(Participant).values(status="consented",
                                             last_seen=now - timedelta(minutes=10)))  # fmt: skip
    with transaction(sessions) as s:
        study = get_study(s, "v")
        assert study_config(study).timeout_minutes == 5  # the current version
        assert release_timed_out(s, study, now) == 1
    with sessions() as s:
        status = {p.external_id: p.status for p in s.query(Participant)}
    assert status == {"prolific:early": "consented", "prolific:late": "timed-out"}
    sessions.kw["bind"].dispose()
