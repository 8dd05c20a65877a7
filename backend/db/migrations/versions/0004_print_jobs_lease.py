"""Print renders are jobs: who asked, progress and the worker's lease on ``print_jobs``.

Revision ID: 0004
Revises: 0003
Create Date: 2026-12-18 22:00:00.000000
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0004"
down_revision: str | Sequence[str] | None = "0003"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

COLUMNS = (
    ("created_by", lambda: sa.Column("created_by", sa.String(length=36), nullable=True)),
    ("progress", lambda: sa.Column("progress", sa.Double(), server_default=sa.text("0"),
                                   nullable=False)),
    ("attempts", lambda: sa.Column("attempts", sa.Integer(), server_default=sa.text("0"),
                                   nullable=False)),
    ("heartbeat_at", lambda: sa.Column("heartbeat_at", sa.DateTime(timezone=True),
                                       nullable=True)),
    ("enqueued_at", lambda: sa.Column("enqueued_at", sa.DateTime(timezone=True),
                                      nullable=True)),
    ("worker", lambda: sa.Column("worker", sa.String(length=255), nullable=True)),
    ("started_at", lambda: sa.Column("started_at", sa.DateTime(timezone=True), nullable=True)),
)


def upgrade() -> None:
    with op.batch_alter_table("print_jobs") as batch:
        for _name, column in COLUMNS:
            batch.add_column(column())
        batch.create_foreign_key(
            op.f("fk_print_jobs_created_by_users"), "users", ["created_by"], ["id"],
            ondelete="SET NULL",
        )
        batch.create_index("ix_print_jobs_state", ["state"], unique=False)


def downgrade() -> None:
    with op.batch_alter_table("print_jobs") as batch:
        batch.drop_index("ix_print_jobs_state")
        batch.drop_constraint(op.f("fk_print_jobs_created_by_users"), type_="foreignkey")
        for name, _column in reversed(COLUMNS):
            batch.drop_column(name)
