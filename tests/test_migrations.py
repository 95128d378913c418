"""The Alembic head matches the models, on SQLite and on PostgreSQL."""

import httpx
from alembic import command
from alembic.autogenerate import compare_metadata
from alembic.config import Config
from alembic.migration import MigrationContext
from sqlalchemy import func, inspect, select

from server.store.db import MIGRATIONS, make_engine, migrate
from server.store.models import Base, Event, Participant, QuestionResponse, Trial
from tests.conftest import LiveServer
from tests.participant_client import Walker


def test_alembic_head_matches_the_models(db_url):
    migrate(db_url)
    migrate(db_url)  # idempotent: a second start migrates nothing
    engine = make_engine(db_url)
    with engine.connect() as conn:
        diff = compare_metadata(MigrationContext.configure(conn), Base.metadata)
        tables = set(inspect(conn).get_table_names())
    engine.dispose()
    assert diff == []
    assert {
        "studies",
        "conditions",
        "participants",
        "trials",
        "question_responses",
        "events",
    } <= tables


def test_recreating_the_participants_table_keeps_every_row_that_refers_to_it(db_url):
    """0006 rebuilds participants on SQLite (batch mode); trials, answers and events stay."""
    with LiveServer(db_url) as live:
        with httpx.Client(base_url=live.url, timeout=60) as http:
            w = Walker(http, "demo", PROLIFIC_PID="kept")
            w.qualify()
            w.trial()

    def counts() -> list[int]:
        engine = make_engine(db_url)
        with engine.connect() as conn:
            out = [
                conn.scalar(select(func.count()).select_from(m))
                for m in (Participant, Trial, QuestionResponse, Event)
            ]
        engine.dispose()
        return out

    before = counts()
    assert before[:3] == [1, 1, 2]
    cfg = Config()
    cfg.set_main_option("script_location", str(MIGRATIONS))
    cfg.set_main_option("sqlalchemy.url", db_url)
    cfg.attributes["engine"] = make_engine(db_url)
    command.downgrade(cfg, "0004")
    assert counts() == before
    command.upgrade(cfg, "head")
    assert counts() == before
