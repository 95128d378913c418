"""a study's configuration stored once: its versions

``studies.config`` and ``studies.seed`` repeated the newest version's
configuration, and ``conditions.planner`` / ``conditions.params`` each
version's conditions; every one was kept in step by hand. The version rows
(``study_versions``) already hold all of it, so the copies go.

Revision ID: 0008
Revises: 0007
Create Date: 2026-12-15
"""

import json
from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0008"
down_revision: str | None = "0007"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("studies", schema=None) as batch_op:
        batch_op.drop_column("config")
        batch_op.drop_column("seed")
    with op.batch_alter_table("conditions", schema=None) as batch_op:
        batch_op.drop_column("planner")
        batch_op.drop_column("params")


def _config(value: object) -> dict:
    return json.loads(value) if isinstance(value, str) else dict(value)  # type: ignore[arg-type]


def downgrade() -> None:
    # The copies are made again from the versions.
    with op.batch_alter_table("studies", schema=None) as batch_op:
        batch_op.add_column(sa.Column("config", sa.JSON(), nullable=True))
        batch_op.add_column(sa.Column("seed", sa.BigInteger(), nullable=True))
    with op.batch_alter_table("conditions", schema=None) as batch_op:
        batch_op.add_column(sa.Column("planner", sa.String(length=50), nullable=True))
        batch_op.add_column(sa.Column("params", sa.JSON(), nullable=True))
    conn = op.get_bind()
    versions = conn.execute(
        sa.text("SELECT study_id, version, config FROM study_versions")
    ).fetchall()
    configs = {(s, v): _config(c) for s, v, c in versions}
    for study_id, version in conn.execute(sa.text("SELECT id, version FROM studies")):
        config = configs[(study_id, version)]
        conn.execute(
            sa.text("UPDATE studies SET config = :c, seed = :s WHERE id = :id"),
            {"c": json.dumps(config), "s": config.get("seed", 0), "id": study_id},
        )
    for cid, study_id, version, name in conn.execute(
        sa.text("SELECT id, study_id, version, name FROM conditions")
    ).fetchall():
        cond = next(c for c in configs[(study_id, version)]["conditions"] if c["name"] == name)
        conn.execute(
            sa.text("UPDATE conditions SET planner = :p, params = :q WHERE id = :id"),
            {"p": cond.get("planner", "stackelberg"), "q": json.dumps(cond.get("params", {})),
             "id": cid},
        )  # fmt: skip
    with op.batch_alter_table("studies", schema=None) as batch_op:
        batch_op.alter_column("config", existing_type=sa.JSON(), nullable=False)
        batch_op.alter_column("seed", existing_type=sa.BigInteger(), nullable=False)
    with op.batch_alter_table("conditions", schema=None) as batch_op:
        batch_op.alter_column("planner", existing_type=sa.String(length=50), nullable=False)
        batch_op.alter_column("params", existing_type=sa.JSON(), nullable=False)
