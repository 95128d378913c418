"""request ids unique per participant, not per database

A request id is the client's own: unique across the whole database, one
participant's id could answer another's request with their data, or make
their next write fail for good. Each of trials, question_responses and
events now keys its request ids by participant.

Revision ID: 0003
Revises: 0002
Create Date: 2026-12-15
"""

from collections.abc import Sequence

from alembic import op

revision: str = "0003"
down_revision: str | None = "0002"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

TABLES = ("trials", "question_responses", "events")


def upgrade() -> None:
    for table in TABLES:
        with op.batch_alter_table(table, schema=None) as batch_op:
            batch_op.drop_constraint(f"uq_{table}_request_id", type_="unique")
            batch_op.create_unique_constraint(
                f"uq_{table}_participant_id_request_id", ["participant_id", "request_id"]
            )


def downgrade() -> None:
    # Fails if two participants have since used the same id: that is what it allows.
    for table in TABLES:
        with op.batch_alter_table(table, schema=None) as batch_op:
            batch_op.drop_constraint(f"uq_{table}_participant_id_request_id", type_="unique")
            batch_op.create_unique_constraint(f"uq_{table}_request_id", ["request_id"])
