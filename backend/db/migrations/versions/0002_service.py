"""Service columns: thumbnails, targets, job progress and cancellation, print renders.

Revision ID: 0002
Revises: 0001
Create Date: 2026-12-15
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0002"
down_revision: str | Sequence[str] | None = "0001"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

STATES = ("queued", "running", "succeeded", "failed", "cancelled")

COLLAGE_COLUMNS = (
    ("target_id", lambda: sa.Column("target_id", sa.String(length=36), nullable=True)),
    ("parent_id", lambda: sa.Column("parent_id", sa.String(length=36), nullable=True)),
    ("preset", lambda: sa.Column("preset", sa.String(length=32), nullable=False,
                                 server_default="balanced")),
    ("layers_key", lambda: sa.Column("layers_key", sa.String(length=255), nullable=True)),
    ("animation_key", lambda: sa.Column("animation_key", sa.String(length=255),
                                        nullable=True)),
    ("levels", lambda: sa.Column("levels", sa.Integer(), server_default=sa.text("1"),
                                 nullable=False)),
    ("level", lambda: sa.Column("level", sa.Integer(), nullable=True)),
    ("metrics", lambda: sa.Column("metrics", sa.JSON(), nullable=True)),
    ("timings", lambda: sa.Column("timings", sa.JSON(), nullable=True)),
    ("cancel_requested", lambda: sa.Column("cancel_requested", sa.Boolean(),
                                           server_default=sa.false(), nullable=False)),
    ("attempts", lambda: sa.Column("attempts", sa.Integer(), server_default=sa.text("0"),
                                   nullable=False)),
    ("heartbeat_at", lambda: sa.Column("heartbeat_at", sa.DateTime(timezone=True),
                                       nullable=True)),
    ("worker", lambda: sa.Column("worker", sa.String(length=255), nullable=True)),
)


def upgrade() -> None:
    op.create_table(
        "targets",
        sa.Column("id", sa.String(length=36), nullable=False),
        sa.Column("sha256", sa.String(length=64), nullable=False),
        sa.Column("key", sa.String(length=255), nullable=False),
        sa.Column("name", sa.String(length=255), nullable=False),
        sa.Column("width", sa.Integer(), nullable=False),
        sa.Column("height", sa.Integer(), nullable=False),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_targets")),
    )
    op.create_index("ix_targets_sha256", "targets", ["sha256"])
    with op.batch_alter_table("photos") as batch:
        batch.add_column(sa.Column("thumbnail_key", sa.String(length=255), nullable=True))
    with op.batch_alter_table("collages") as batch:
        for _name, column in COLLAGE_COLUMNS:
            batch.add_column(column())
        batch.create_foreign_key(
            op.f("fk_collages_target_id_targets"), "targets", ["target_id"], ["id"],
            ondelete="SET NULL",
        )
    allowed = ", ".join(f"'{state}'" for state in STATES)
    op.create_table(
        "print_jobs",
        sa.Column("id", sa.String(length=36), nullable=False),
        sa.Column("collage_id", sa.String(length=36), nullable=False),
        sa.Column("size", sa.Integer(), nullable=False),
        sa.Column("state", sa.String(length=16), nullable=False),
        sa.Column("result_key", sa.String(length=255), nullable=True),
        sa.Column("error", sa.Text(), nullable=True),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("finished_at", sa.DateTime(timezone=True), nullable=True),
        sa.CheckConstraint(f"state IN ({allowed})", name=op.f("ck_print_jobs_state")),
        sa.ForeignKeyConstraint(
            ["collage_id"], ["collages.id"],
            name=op.f("fk_print_jobs_collage_id_collages"), ondelete="CASCADE",
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_print_jobs")),
        sa.UniqueConstraint("collage_id", "size", name=op.f("uq_print_jobs_collage_id_size")),
    )


def downgrade() -> None:
    op.drop_table("print_jobs")
    with op.batch_alter_table("collages") as batch:
        batch.drop_constraint(op.f("fk_collages_target_id_targets"), type_="foreignkey")
        for name, _column in reversed(COLLAGE_COLUMNS):
            batch.drop_column(name)
    with op.batch_alter_table("photos") as batch:
        batch.drop_column("thumbnail_key")
    op.drop_index("ix_targets_sha256", table_name="targets")
    op.drop_table("targets")
