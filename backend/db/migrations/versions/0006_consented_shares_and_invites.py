"""Consent for shares and invites: a share is an offer until the receiving team accepts
it (``library_shares.accepted_at``, ``offered_by``); an invite may be addressed to an
e-mail address (``invites.email``); a collage remembers the team whose members see it
(``collages.team_id``).

Shares made before this revision stay accepted. A collage's team is the library's team
if its creator is a member of it, else the first team (by id) the library is shared
with that the creator belongs to, else none (only its creator sees it).

Revision ID: 0006
Revises: 0005
Create Date: 2026-12-18 22:00:00
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0006"
down_revision: str | Sequence[str] | None = "0005"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

_OWN_TEAM = """
UPDATE collages SET team_id = (
    SELECT libraries.team_id FROM libraries
    JOIN memberships ON memberships.team_id = libraries.team_id
    WHERE libraries.id = collages.library_id AND memberships.user_id = collages.created_by)
"""
_SHARED_TEAM = """
UPDATE collages SET team_id = (
    SELECT MIN(library_shares.team_id) FROM library_shares
    JOIN memberships ON memberships.team_id = library_shares.team_id
    WHERE library_shares.library_id = collages.library_id
      AND memberships.user_id = collages.created_by)
WHERE team_id IS NULL
"""


def upgrade() -> None:
    with op.batch_alter_table("library_shares", schema=None) as batch_op:
        batch_op.add_column(sa.Column("offered_by", sa.String(length=36), nullable=True))
        batch_op.add_column(sa.Column("accepted_at", sa.DateTime(timezone=True),
                                      nullable=True))
        batch_op.create_index("ix_library_shares_team_id", ["team_id"], unique=False)
        batch_op.create_foreign_key(batch_op.f("fk_library_shares_offered_by_users"),
                                    "users", ["offered_by"], ["id"], ondelete="SET NULL")
    op.execute("UPDATE library_shares SET accepted_at = created_at")

    with op.batch_alter_table("invites", schema=None) as batch_op:
        batch_op.add_column(sa.Column("email", sa.String(length=320), nullable=True))
        batch_op.create_index("ix_invites_email", ["email"], unique=False)

    with op.batch_alter_table("collages", schema=None) as batch_op:
        batch_op.add_column(sa.Column("team_id", sa.String(length=36), nullable=True))
        batch_op.create_index("ix_collages_team_id", ["team_id"], unique=False)
        batch_op.create_foreign_key(batch_op.f("fk_collages_team_id_teams"), "teams",
                                    ["team_id"], ["id"], ondelete="SET NULL")
    op.execute(_OWN_TEAM)
    op.execute(_SHARED_TEAM)


def downgrade() -> None:
    with op.batch_alter_table("collages", schema=None) as batch_op:
        batch_op.drop_constraint(batch_op.f("fk_collages_team_id_teams"), type_="foreignkey")
        batch_op.drop_index("ix_collages_team_id")
        batch_op.drop_column("team_id")

    with op.batch_alter_table("invites", schema=None) as batch_op:
        batch_op.drop_index("ix_invites_email")
        batch_op.drop_column("email")

    op.execute("DELETE FROM library_shares WHERE accepted_at IS NULL")
    with op.batch_alter_table("library_shares", schema=None) as batch_op:
        batch_op.drop_constraint(batch_op.f("fk_library_shares_offered_by_users"),
                                 type_="foreignkey")
        batch_op.drop_index("ix_library_shares_team_id")
        batch_op.drop_column("accepted_at")
        batch_op.drop_column("offered_by")
