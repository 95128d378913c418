"""The Alembic head matches the models, on SQLite and on PostgreSQL."""

from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext
from sqlalchemy import inspect

from server.store.db import make_engine, migrate
from server.store.models import Base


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
