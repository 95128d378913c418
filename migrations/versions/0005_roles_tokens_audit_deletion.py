"""roles per study, tokens that end, the audit log, deletion on request, pseudonyms

- experimenters.is_admin (existing accounts could do everything: they become admins);
- api_tokens.expires_at / revoked_at (tokens issued before never ended: they are dropped,
  and everyone signs in again);
- study_roles, audit_log, sign_in_attempts;
- studies.free_arrivals and studies.pseudonym_key (a fresh random key per study);
- events.participant_id ON DELETE CASCADE, so deleting a participant deletes their events.
  SQLite cannot alter a foreign key: the table is copied (env.py turns foreign keys off
  for the copy, or dropping the old table would check them).

Revision ID: 0005
Revises: 0004
Create Date: 2026-12-15
"""

import secrets
from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0005"
down_revision: str | None = "0004"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

EVENTS_FK = "fk_events_participant_id_participants"


def upgrade() -> None:
    with op.batch_alter_table("experimenters", schema=None) as batch_op:
        batch_op.add_column(
            sa.Column("is_admin", sa.Boolean(), nullable=False, server_default=sa.true())
        )
    with op.batch_alter_table("experimenters", schema=None) as batch_op:
        batch_op.alter_column("is_admin", server_default=sa.false())

    op.execute("DELETE FROM api_tokens")
    with op.batch_alter_table("api_tokens", schema=None) as batch_op:
        batch_op.add_column(sa.Column("expires_at", sa.DateTime(timezone=True), nullable=False))
        batch_op.add_column(sa.Column("revoked_at", sa.DateTime(timezone=True), nullable=True))

    with op.batch_alter_table("studies", schema=None) as batch_op:
        batch_op.add_column(
            sa.Column("free_arrivals", sa.JSON(), nullable=False, server_default="[]")
        )
        batch_op.add_column(sa.Column("pseudonym_key", sa.String(length=64), nullable=True))
    studies = sa.table("studies", sa.column("id", sa.Integer), sa.column("pseudonym_key"))
    conn = op.get_bind()
    for (study_id,) in conn.execute(sa.select(studies.c.id)).all():
        conn.execute(
            studies.update()
            .where(studies.c.id == study_id)
            .values(pseudonym_key=secrets.token_hex(32))
        )
    with op.batch_alter_table("studies", schema=None) as batch_op:
        batch_op.alter_column("pseudonym_key", existing_type=sa.String(length=64), nullable=False)

    with op.batch_alter_table("events", schema=None, recreate="always") as batch_op:
        batch_op.drop_constraint(EVENTS_FK, type_="foreignkey")
        batch_op.create_foreign_key(
            EVENTS_FK, "participants", ["participant_id"], ["id"], ondelete="CASCADE"
        )

    op.create_table(
        "study_roles",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("study_id", sa.Integer(), nullable=False),
        sa.Column("experimenter_id", sa.Integer(), nullable=False),
        sa.Column("role", sa.String(length=16), nullable=False),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.CheckConstraint(
            "role IN ('viewer', 'editor', 'owner')", name=op.f("ck_study_roles_role")
        ),
        sa.ForeignKeyConstraint(
            ["experimenter_id"],
            ["experimenters.id"],
            name=op.f("fk_study_roles_experimenter_id_experimenters"),
            ondelete="CASCADE",
        ),
        sa.ForeignKeyConstraint(
            ["study_id"],
            ["studies.id"],
            name=op.f("fk_study_roles_study_id_studies"),
            ondelete="CASCADE",
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_study_roles")),
        sa.UniqueConstraint(
            "study_id", "experimenter_id", name=op.f("uq_study_roles_study_id_experimenter_id")
        ),
    )
    op.create_table(
        "audit_log",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("study_id", sa.Integer(), nullable=True),
        sa.Column("actor_id", sa.Integer(), nullable=True),
        sa.Column("actor", sa.String(length=120), nullable=False),
        sa.Column("action", sa.String(length=50), nullable=False),
        sa.Column("data", sa.JSON(), nullable=False),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.ForeignKeyConstraint(
            ["actor_id"],
            ["experimenters.id"],
            name=op.f("fk_audit_log_actor_id_experimenters"),
            ondelete="SET NULL",
        ),
        sa.ForeignKeyConstraint(
            ["study_id"],
            ["studies.id"],
            name=op.f("fk_audit_log_study_id_studies"),
            ondelete="CASCADE",
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_audit_log")),
    )
    op.create_index("ix_audit_log_study_id_id", "audit_log", ["study_id", "id"])
    op.create_table(
        "sign_in_attempts",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("username", sa.String(length=100), nullable=False),
        sa.Column("address", sa.String(length=100), nullable=False),
        sa.Column("at", sa.DateTime(timezone=True), nullable=False),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_sign_in_attempts")),
    )
    op.create_index("ix_sign_in_attempts_username_at", "sign_in_attempts", ["username", "at"])
    op.create_index("ix_sign_in_attempts_address_at", "sign_in_attempts", ["address", "at"])


def downgrade() -> None:
    op.drop_index("ix_sign_in_attempts_address_at", table_name="sign_in_attempts")
    op.drop_index("ix_sign_in_attempts_username_at", table_name="sign_in_attempts")
    op.drop_table("sign_in_attempts")
    op.drop_index("ix_audit_log_study_id_id", table_name="audit_log")
    op.drop_table("audit_log")
    op.drop_table("study_roles")
    with op.batch_alter_table("events", schema=None, recreate="always") as batch_op:
        batch_op.drop_constraint(EVENTS_FK, type_="foreignkey")
        batch_op.create_foreign_key(EVENTS_FK, "participants", ["participant_id"], ["id"])
    with op.batch_alter_table("studies", schema=None) as batch_op:
        batch_op.drop_column("pseudonym_key")
        batch_op.drop_column("free_arrivals")
    with op.batch_alter_table("api_tokens", schema=None) as batch_op:
        batch_op.drop_column("revoked_at")
        batch_op.drop_column("expires_at")
    with op.batch_alter_table("experimenters", schema=None) as batch_op:
        batch_op.drop_column("is_admin")
