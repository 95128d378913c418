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


def test_0005_keeps_the_event_log_and_makes_deleting_a_participant_delete_their_events(db_url):
    from alembic import command
    from alembic.config import Config
    from sqlalchemy import text

    from server.store.db import MIGRATIONS

    cfg = Config()
    cfg.set_main_option("script_location", str(MIGRATIONS))
    cfg.set_main_option("sqlalchemy.url", db_url)
    cfg.attributes["engine"] = make_engine(db_url)
    command.upgrade(cfg, "0004")
    engine = make_engine(db_url)
    with engine.begin() as conn:
        conn.execute(text(
            "INSERT INTO studies (id, name, version, config, state, seed, preview_key, arrivals,"
            " created_at) VALUES (1, 's', 1, '{}', 'open', 1, 'k', 1, '2026-01-01')"
        ))  # fmt: skip
        conn.execute(text(
            "INSERT INTO conditions (id, study_id, version, name, planner, params)"
            " VALUES (1, 1, 1, 'a', 'stackelberg', '{}')"
        ))  # fmt: skip
        conn.execute(text(
            "INSERT INTO participants (id, study_id, token, external, arrival, condition_id,"
            " study_version, excluded, status, step, schedule, memory, score, preview,"
            " created_at, last_seen) VALUES (1, 1, 't', '{}', 0, 1, 1, false, 'started', '{}',"
            " '[]', '{}', 0, false, '2026-01-01', '2026-01-01')"
        ))  # fmt: skip
        conn.execute(text(
            "INSERT INTO events (study_id, participant_id, kind, data, created_at)"
            " VALUES (1, 1, 'started', '{}', '2026-01-01'), (1, NULL, 'study-created', '{}',"
            " '2026-01-01')"
        ))  # fmt: skip
        conn.execute(text(
            "INSERT INTO experimenters (id, username, password_hash, created_at)"
            " VALUES (1, 'old', 'x', '2026-01-01')"
        ))  # fmt: skip
    migrate(db_url)
    with engine.begin() as conn:
        assert conn.execute(text("SELECT count(*) FROM events")).scalar() == 2
        key = conn.execute(text("SELECT pseudonym_key FROM studies")).scalar()
        assert len(key) == 64
        # An account from before could do everything; it keeps that as an admin.
        assert conn.execute(text("SELECT is_admin FROM experimenters")).scalar() in (True, 1)
        conn.execute(text("DELETE FROM participants WHERE id = 1"))
        kinds = conn.execute(text("SELECT kind FROM events")).scalars().all()
    engine.dispose()
    assert kinds == ["study-created"]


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
    command.downgrade(cfg, "0005")
    assert counts() == before
    command.upgrade(cfg, "head")
    assert counts() == before
