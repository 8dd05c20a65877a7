"""What ``photocollage check`` compares storage with: the keys the database refers to,
the photos' originals, and the libraries that have indexed photos."""

from __future__ import annotations

import sqlalchemy as sa
from sqlalchemy.orm import Session

from backend.db.models import KEY_COLUMNS, Photo, PhotoState


def referenced_keys(session: Session) -> set[str]:
    """Every storage key a row refers to."""
    keys: set[str] = set()
    for column in KEY_COLUMNS:
        keys |= {key for key in session.scalars(sa.select(column).distinct()) if key}
    return keys


def originals(session: Session) -> list[tuple[str, str, str]]:
    """Every photo as ``(id, original name, original's key)``."""
    rows = session.execute(sa.select(Photo.id, Photo.original_name, Photo.original_key))
    return [tuple(row) for row in rows]


def indexed_libraries(session: Session) -> list[str]:
    """The libraries that have indexed photos (so should have an index)."""
    return list(session.scalars(sa.select(Photo.library_id).distinct()
                                .where(Photo.state == PhotoState.INDEXED)))
