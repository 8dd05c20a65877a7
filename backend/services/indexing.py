"""What indexing a library reads and writes: its photos' originals, and each photo's state
once the engine has indexed or rejected it (its size and thumbnail with it)."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path

import sqlalchemy as sa
from sqlalchemy.orm import Session

from backend.db.models import Library, Photo, PhotoState
from backend.storage import Storage


@dataclass(frozen=True, slots=True)
class Indexed:
    """A photo as the engine's store has it: its size and its thumbnail's file."""

    height: int
    width: int
    thumbnail: Path


def photos_of(session: Session, library_id: str) -> list[tuple[str, str, PhotoState]] | None:
    """Every photo of the library as ``(id, original's key, state)``; None when the library
    is gone."""
    if session.get(Library, library_id) is None:
        return None
    rows = session.execute(sa.select(Photo.id, Photo.original_key, Photo.state)
                           .where(Photo.library_id == library_id))
    return [tuple(row) for row in rows]


def record(session: Session, storage: Storage, library_id: str,
           rejected: Mapping[str, str], indexed: Callable[[str], Indexed | None]) -> None:
    """The library's pending photos that the engine rejected (``rejected``: the reason by
    photo id) or indexed (``indexed``: the store's photo of a content hash, if any; its
    thumbnail is stored) are so (the caller commits)."""
    photos = session.scalars(sa.select(Photo).where(Photo.library_id == library_id,
                                                    Photo.state == PhotoState.PENDING))
    for photo in photos:
        if photo.id in rejected:
            photo.state, photo.reason = PhotoState.REJECTED, rejected[photo.id]
        elif (found := indexed(photo.sha256)) is not None:
            photo.width, photo.height = found.width, found.height
            photo.thumbnail_key = storage.put_file(found.thumbnail, suffix=".jpg")
            photo.state, photo.reason = PhotoState.INDEXED, None


def library_ids(session: Session) -> list[str]:
    """Every library's id."""
    return list(session.scalars(sa.select(Library.id)))


def mark_pending(session: Session, library_id: str) -> None:
    """Every photo of the library waits to be indexed again (its index is being rebuilt;
    the caller commits)."""
    session.execute(sa.update(Photo).where(Photo.library_id == library_id)
                    .values(state=PhotoState.PENDING, reason=None))
