"""Print output people can take to a printer, and the deep-zoom pyramid: a print render
has a ``format`` (``png``, ``jpeg``, ``tiff``, or ``dzi`` for the tile pyramid), the
``dpi`` written into it and a JPEG ``quality``, and once rendered how much it enlarges
its source photos (``upscale``, ``upscaled_tiles``). One render per collage, size,
format, dpi and quality.

Renders made before this revision are PNGs with no DPI stated.

Revision ID: 0007
Revises: 0006
Create Date: 2026-12-19 01:00:00
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0007"
down_revision: str | Sequence[str] | None = "0006"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

COLUMNS = (
    ("format", lambda: sa.Column("format", sa.String(length=8), server_default=sa.text("'png'"),
                                 nullable=False)),
    ("dpi", lambda: sa.Column("dpi", sa.Integer(), server_default=sa.text("0"), nullable=False)),
    ("quality", lambda: sa.Column("quality", sa.Integer(), server_default=sa.text("0"),
                                  nullable=False)),
    ("upscale", lambda: sa.Column("upscale", sa.Double(), nullable=True)),
    ("upscaled_tiles", lambda: sa.Column("upscaled_tiles", sa.Integer(), nullable=True)),
)
OLD_UNIQUE = "uq_print_jobs_collage_id_size"
NEW_UNIQUE = "uq_print_jobs_collage_id_size_format_dpi_quality"


def upgrade() -> None:
    with op.batch_alter_table("print_jobs") as batch:
        for _name, column in COLUMNS:
            batch.add_column(column())
        batch.drop_constraint(OLD_UNIQUE, type_="unique")
        batch.create_unique_constraint(NEW_UNIQUE, ["collage_id", "size", "format", "dpi",
                                                    "quality"])


def downgrade() -> None:
    op.execute("DELETE FROM print_jobs WHERE format <> 'png' OR dpi <> 0")
    with op.batch_alter_table("print_jobs") as batch:
        batch.drop_constraint(NEW_UNIQUE, type_="unique")
        batch.create_unique_constraint(OLD_UNIQUE, ["collage_id", "size"])
        for name, _column in reversed(COLUMNS):
            batch.drop_column(name)
