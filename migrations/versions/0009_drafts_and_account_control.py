"""drafts and account control: a study starts as a draft; passwords reset, accounts disabled

A study is created as ``draft`` (previews only) and opened explicitly, once its
exits have their own codes; studies that exist already keep their state.
An admin's reset marks an account ``must_change_password`` (it may do nothing
else until it has chosen a new password), and a disabled account has
``disabled_at`` (no sign-in, its tokens revoked when it was disabled).
On SQLite the studies table is recreated (batch mode) to change its check;
migrations/env.py turns foreign keys off for the copy, so nothing cascades.

Revision ID: 0009
Revises: 0008
Create Date: 2026-12-16
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0009"
down_revision: str | None = "0008"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

OLD = ("open", "paused", "closed")
NEW = ("draft", *OLD)


def _in(values: tuple[str, ...]) -> str:
    return f"state IN ({', '.join(repr(v) for v in values)})"


def upgrade() -> None:
    with op.batch_alter_table("studies", schema=None) as batch_op:
        batch_op.drop_constraint(op.f("ck_studies_study_state"), type_="check")
        batch_op.create_check_constraint(op.f("ck_studies_study_state"), _in(NEW))
    with op.batch_alter_table("experimenters", schema=None) as batch_op:
        batch_op.add_column(
            sa.Column(
                "must_change_password", sa.Boolean(), server_default=sa.false(), nullable=False
            )
        )
        batch_op.add_column(sa.Column("disabled_at", sa.DateTime(timezone=True), nullable=True))


def downgrade() -> None:
    # A draft takes no one; so does a paused study, the old schema's nearest state.
    op.execute("UPDATE studies SET state = 'paused' WHERE state = 'draft'")
    with op.batch_alter_table("studies", schema=None) as batch_op:
        batch_op.drop_constraint(op.f("ck_studies_study_state"), type_="check")
        batch_op.create_check_constraint(op.f("ck_studies_study_state"), _in(OLD))
    with op.batch_alter_table("experimenters", schema=None) as batch_op:
        batch_op.drop_column("disabled_at")
        batch_op.drop_column("must_change_password")
