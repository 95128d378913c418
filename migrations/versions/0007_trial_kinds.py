"""trials say what kind of interaction they hold

``trials.kind`` is online, live or simulated. Live and simulated trials used
to store a made-up choice (from who went first) and a reaction time of 0;
they now store none (who went first stays in ``outcome``). Existing rows are
told apart by the request ids each kind was stored with (``live-...``,
``sim-...``).

Revision ID: 0007
Revises: 0006
Create Date: 2026-12-15
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0007"
down_revision: str | None = "0006"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("trials", schema=None) as batch_op:
        batch_op.add_column(
            sa.Column("kind", sa.String(length=16), nullable=False, server_default="online")
        )
        batch_op.alter_column("choice", existing_type=sa.String(length=16), nullable=True)
        batch_op.alter_column("reaction_ms", existing_type=sa.Float(), nullable=True)
    op.execute("UPDATE trials SET kind = 'live' WHERE request_id LIKE 'live-%'")
    op.execute("UPDATE trials SET kind = 'simulated' WHERE request_id LIKE 'sim-%'")
    op.execute("UPDATE trials SET choice = NULL, reaction_ms = NULL WHERE kind <> 'online'")
    with op.batch_alter_table("trials", schema=None) as batch_op:
        batch_op.alter_column("kind", existing_type=sa.String(length=16), server_default=None)
        batch_op.create_check_constraint(
            op.f("ck_trials_trial_kind"), "kind IN ('online', 'live', 'simulated')"
        )
        batch_op.create_check_constraint(
            op.f("ck_trials_trial_answer"),
            "(kind = 'online') = (choice IS NOT NULL AND reaction_ms IS NOT NULL)",
        )


def downgrade() -> None:
    # The made-up answers come back: who went first, and 0 ms.
    op.execute(
        """UPDATE trials SET reaction_ms = 0, choice = CASE
        WHEN CAST(outcome AS TEXT) LIKE '%"first": "human"%' THEN 'pass' ELSE 'yield' END
        WHERE kind <> 'online'"""
    )
    with op.batch_alter_table("trials", schema=None) as batch_op:
        batch_op.drop_constraint(op.f("ck_trials_trial_answer"), type_="check")
        batch_op.drop_constraint(op.f("ck_trials_trial_kind"), type_="check")
        batch_op.alter_column("reaction_ms", existing_type=sa.Float(), nullable=False)
        batch_op.alter_column("choice", existing_type=sa.String(length=16), nullable=False)
        batch_op.drop_column("kind")
