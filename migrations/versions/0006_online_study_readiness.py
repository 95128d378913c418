"""online-study readiness: allocation after the questions, "full" and "unsupported"
exits, and the stimulus quality of every trial

A participant's condition slot and Latin-square row are now given when they
have passed the qualifying questions (so declines and screen-outs use none),
so ``condition_id`` may be empty until then and ``latin_row`` holds the row.
Arrivals turned away because every condition is full get the status "full",
browsers that fail the requirements check "unsupported". Trials get the
stimulus-quality columns the participant's page measures (all nullable: bots
and live drives have none), attention checks are marked and scored, and
post-study survey answers get their table.
On SQLite the table is recreated (batch mode); migrations/env.py turns foreign
keys off for the copy, so dropping the old table cascades into no trial.

Revision ID: 0006
Revises: 0005
Create Date: 2026-12-15
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0006"
down_revision: str | None = "0005"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

OLD = ("started", "consented", "screened-out", "in-progress", "completed", "withdrawn", "timed-out")
NEW = (*OLD, "full", "unsupported")
QUALITY = [
    ("frame_median_ms", sa.Float()),
    ("frame_p95_ms", sa.Float()),
    ("frame_max_ms", sa.Float()),
    ("dropped_frames", sa.Integer()),
    ("hidden_ms", sa.Float()),
    ("blur_events", sa.Integer()),
    ("replays", sa.Integer()),
    ("viewport_w", sa.Integer()),
    ("viewport_h", sa.Integer()),
    ("device_pixel_ratio", sa.Float()),
]


def _in(values: tuple[str, ...]) -> str:
    return f"status IN ({', '.join(repr(v) for v in values)})"


def upgrade() -> None:
    with op.batch_alter_table("participants", schema=None) as batch_op:
        batch_op.add_column(sa.Column("latin_row", sa.Integer(), nullable=True))
        batch_op.alter_column("condition_id", existing_type=sa.Integer(), nullable=True)
        batch_op.drop_constraint(op.f("ck_participants_participant_status"), type_="check")
        batch_op.create_check_constraint(op.f("ck_participants_participant_status"), _in(NEW))
        batch_op.create_check_constraint(
            op.f("ck_participants_latin_row_nonnegative"), "latin_row >= 0"
        )
    # Participants who started before keep their schedules; their row is the one their
    # arrival index gave them (the old rule), which nothing counts any more.
    with op.batch_alter_table("trials", schema=None) as batch_op:
        for name, kind in QUALITY:
            batch_op.add_column(sa.Column(name, kind, nullable=True))
        batch_op.add_column(
            sa.Column("attention", sa.Boolean(), server_default=sa.false(), nullable=False)
        )
        batch_op.add_column(sa.Column("attention_correct", sa.Boolean(), nullable=True))
    op.create_table(
        "survey_responses",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("participant_id", sa.Integer(), nullable=False),
        sa.Column("item", sa.String(length=100), nullable=False),
        sa.Column("answer", sa.Text(), nullable=True),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.ForeignKeyConstraint(
            ["participant_id"],
            ["participants.id"],
            name=op.f("fk_survey_responses_participant_id_participants"),
            ondelete="CASCADE",
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_survey_responses")),
        sa.UniqueConstraint(
            "participant_id", "item", name=op.f("uq_survey_responses_participant_id_item")
        ),
    )


def downgrade() -> None:
    op.drop_table("survey_responses")
    with op.batch_alter_table("trials", schema=None) as batch_op:
        batch_op.drop_column("attention_correct")
        batch_op.drop_column("attention")
        for name, _ in reversed(QUALITY):
            batch_op.drop_column(name)
    with op.batch_alter_table("participants", schema=None) as batch_op:
        batch_op.drop_constraint(op.f("ck_participants_latin_row_nonnegative"), type_="check")
        batch_op.drop_constraint(op.f("ck_participants_participant_status"), type_="check")
        batch_op.create_check_constraint(op.f("ck_participants_participant_status"), _in(OLD))
        batch_op.alter_column("condition_id", existing_type=sa.Integer(), nullable=False)
        batch_op.drop_column("latin_row")
