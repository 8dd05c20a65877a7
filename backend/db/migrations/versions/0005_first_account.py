"""users.first_account: a unique marker so that exactly one sign-up becomes the first
account (the administrator), however many arrive at once on a fresh install.

Revision ID: 0005
Revises: 0004
Create Date: 2026-12-18
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0005"
down_revision: str | Sequence[str] | None = "0004"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("users", schema=None) as batch_op:
        batch_op.add_column(sa.Column("first_account", sa.Boolean(), nullable=True))
        batch_op.create_unique_constraint(batch_op.f("uq_users_first_account"),
                                          ["first_account"])
    # an existing install: its oldest administrator was its first account
    users = sa.table("users", sa.column("id", sa.String), sa.column("is_admin", sa.Boolean),
                     sa.column("created_at", sa.DateTime), sa.column("first_account",
                                                                     sa.Boolean))
    oldest = (sa.select(users.c.id).where(users.c.is_admin == sa.true())
              .order_by(users.c.created_at, users.c.id).limit(1).scalar_subquery())
    op.execute(sa.update(users).where(users.c.id == oldest).values(first_account=True))


def downgrade() -> None:
    with op.batch_alter_table("users", schema=None) as batch_op:
        batch_op.drop_constraint(batch_op.f("uq_users_first_account"), type_="unique")
        batch_op.drop_column("first_account")
