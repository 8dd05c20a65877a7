"""Initial schema: libraries, photos, collages, collage_passes, job_events.

Revision ID: 0001
Revises:
Create Date: 2026-12-14

Written against ``backend.db.models`` at that date and frozen: later model
changes get their own revision. Timestamps are ``timestamp with time zone``
(UTC; SQLite stores the UTC value), states are VARCHAR(16) with a CHECK.
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0001"
down_revision: str | Sequence[str] | None = None
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

PHOTO_STATES = ("pending", "indexed", "rejected")
COLLAGE_STATES = ("queued", "running", "succeeded", "failed", "cancelled")


def _timestamp(name: str, *, nullable: bool = False) -> sa.Column:
    return sa.Column(name, sa.DateTime(timezone=True), nullable=nullable)


def _state(table: str, states: tuple[str, ...]) -> tuple[sa.Column, sa.CheckConstraint]:
    allowed = ", ".join(f"'{state}'" for state in states)
    return (
        sa.Column("state", sa.String(length=16), nullable=False),
        sa.CheckConstraint(f"state IN ({allowed})", name=op.f(f"ck_{table}_state")),
    )


def upgrade() -> None:
    op.create_table(
        "libraries",
        sa.Column("id", sa.String(length=36), nullable=False),
        sa.Column("name", sa.String(length=200), nullable=False),
        sa.Column("photo_count", sa.Integer(), server_default=sa.text("0"), nullable=False),
        _timestamp("created_at"),
        _timestamp("updated_at"),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_libraries")),
    )
    op.create_index("ix_libraries_created_at", "libraries", ["created_at"])

    op.create_table(
        "photos",
        sa.Column("id", sa.String(length=36), nullable=False),
        sa.Column("library_id", sa.String(length=36), nullable=False),
        sa.Column("sha256", sa.String(length=64), nullable=False),
        sa.Column("original_key", sa.String(length=255), nullable=False),
        sa.Column("original_name", sa.String(length=255), nullable=False),
        sa.Column("size_bytes", sa.BigInteger(), nullable=False),
        sa.Column("width", sa.Integer(), nullable=True),
        sa.Column("height", sa.Integer(), nullable=True),
        *_state("photos", PHOTO_STATES),
        sa.Column("reason", sa.Text(), nullable=True),
        _timestamp("created_at"),
        sa.ForeignKeyConstraint(
            ["library_id"], ["libraries.id"],
            name=op.f("fk_photos_library_id_libraries"), ondelete="CASCADE",
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_photos")),
        sa.UniqueConstraint("library_id", "sha256", name=op.f("uq_photos_library_id_sha256")),
    )
    op.create_index("ix_photos_library_id_created_at", "photos", ["library_id", "created_at"])
    op.create_index("ix_photos_library_id_state", "photos", ["library_id", "state"])

    op.create_table(
        "collages",
        sa.Column("id", sa.String(length=36), nullable=False),
        sa.Column("library_id", sa.String(length=36), nullable=False),
        *_state("collages", COLLAGE_STATES),
        sa.Column("params", sa.JSON(), nullable=False),
        sa.Column("seed", sa.BigInteger(), nullable=True),
        sa.Column("target_key", sa.String(length=255), nullable=False),
        sa.Column("result_key", sa.String(length=255), nullable=True),
        sa.Column("plan_key", sa.String(length=255), nullable=True),
        sa.Column("error", sa.Text(), nullable=True),
        sa.Column("progress", sa.Double(), server_default=sa.text("0"), nullable=False),
        sa.Column("stage", sa.String(length=64), nullable=True),
        _timestamp("created_at"),
        _timestamp("started_at", nullable=True),
        _timestamp("finished_at", nullable=True),
        sa.ForeignKeyConstraint(
            ["library_id"], ["libraries.id"],
            name=op.f("fk_collages_library_id_libraries"), ondelete="CASCADE",
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_collages")),
    )
    op.create_index(
        "ix_collages_library_id_created_at", "collages", ["library_id", "created_at"]
    )
    op.create_index("ix_collages_state_created_at", "collages", ["state", "created_at"])

    op.create_table(
        "collage_passes",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("collage_id", sa.String(length=36), nullable=False),
        sa.Column("level", sa.Integer(), nullable=False),
        sa.Column("image_key", sa.String(length=255), nullable=False),
        sa.Column("error_map_key", sa.String(length=255), nullable=False),
        sa.Column("active_key", sa.String(length=255), nullable=True),
        sa.Column("metrics", sa.JSON(), nullable=False),
        _timestamp("created_at"),
        sa.ForeignKeyConstraint(
            ["collage_id"], ["collages.id"],
            name=op.f("fk_collage_passes_collage_id_collages"), ondelete="CASCADE",
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_collage_passes")),
        sa.UniqueConstraint(
            "collage_id", "level", name=op.f("uq_collage_passes_collage_id_level")
        ),
    )

    op.create_table(
        "job_events",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("collage_id", sa.String(length=36), nullable=False),
        sa.Column("type", sa.String(length=32), nullable=False),
        sa.Column("payload", sa.JSON(), nullable=False),
        _timestamp("created_at"),
        sa.ForeignKeyConstraint(
            ["collage_id"], ["collages.id"],
            name=op.f("fk_job_events_collage_id_collages"), ondelete="CASCADE",
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_job_events")),
        sqlite_autoincrement=True,
    )
    op.create_index("ix_job_events_collage_id_id", "job_events", ["collage_id", "id"])


def downgrade() -> None:
    op.drop_index("ix_job_events_collage_id_id", table_name="job_events")
    op.drop_table("job_events")
    op.drop_table("collage_passes")
    op.drop_index("ix_collages_state_created_at", table_name="collages")
    op.drop_index("ix_collages_library_id_created_at", table_name="collages")
    op.drop_table("collages")
    op.drop_index("ix_photos_library_id_state", table_name="photos")
    op.drop_index("ix_photos_library_id_created_at", table_name="photos")
    op.drop_table("photos")
    op.drop_index("ix_libraries_created_at", table_name="libraries")
    op.drop_table("libraries")
