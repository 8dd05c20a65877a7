"""Library use-cases: create, list, rename, delete; list and remove photos; queue indexing."""

from __future__ import annotations

import shutil
from collections.abc import Sequence
from dataclasses import dataclass

import sqlalchemy as sa
from sqlalchemy.orm import Session

from backend.db.models import Library, Photo, PhotoState
from backend.queue import INDEX_LIBRARY, TaskQueue
from backend.services import access
from backend.services.access import Action
from backend.services.errors import InvalidInput
from backend.services.uploads import discard_unreferenced
from backend.settings import Settings
from backend.storage import Storage


@dataclass(frozen=True, slots=True)
class Page:
    items: Sequence[object]
    total: int
    offset: int
    limit: int


def _clean_name(name: str) -> str:
    name = " ".join(name.split())
    if not name:
        raise InvalidInput("a library needs a name", code="invalid_name",
                           details={"field": "name"})
    if len(name) > 200:
        raise InvalidInput("a library name has at most 200 characters", code="invalid_name",
                           details={"field": "name"})
    return name


def create(session: Session, name: str) -> Library:
    library = Library(name=_clean_name(name))
    session.add(library)
    session.flush()
    return library


def list_libraries(session: Session, *, offset: int = 0, limit: int = 50) -> Page:
    visible = sa.select(Library).order_by(Library.created_at.desc(), Library.id)
    rows = [r for r in session.scalars(visible.offset(offset).limit(limit))
            if access.allowed(r, Action.READ)]
    total = session.scalar(sa.select(sa.func.count()).select_from(Library)) or 0
    return Page(rows, total, offset, limit)


def rename(session: Session, library_id: str, name: str) -> Library:
    library = access.library(session, library_id, Action.WRITE)
    library.name = _clean_name(name)
    session.flush()
    return library


def state_counts(session: Session, library_id: str) -> dict[str, int]:
    query = (sa.select(Photo.state, sa.func.count()).where(Photo.library_id == library_id)
             .group_by(Photo.state))
    counts = {state.value: 0 for state in PhotoState}
    counts.update({state.value: n for state, n in session.execute(query)})
    return counts


def delete(session: Session, storage: Storage, settings: Settings, library_id: str) -> None:
    """Delete the library, its photos and collages; then the files only it used."""
    library = access.library(session, library_id, Action.DELETE)
    keys = list(session.scalars(sa.select(Photo.original_key)
                                .where(Photo.library_id == library.id)))
    thumbs = list(session.scalars(sa.select(Photo.thumbnail_key)
                                  .where(Photo.library_id == library.id,
                                         Photo.thumbnail_key.is_not(None))))
    session.delete(library)
    session.flush()
    discard_unreferenced(session, storage, keys)
    for key in set(thumbs):
        if not session.scalar(sa.select(sa.func.count()).where(Photo.thumbnail_key == key)):
            storage.delete(key)
    shutil.rmtree(settings.stores_dir / library.id, ignore_errors=True)


def list_photos(session: Session, library_id: str, *, offset: int = 0, limit: int = 100,
                state: PhotoState | None = None) -> Page:
    library = access.library(session, library_id, Action.READ)
    where = [Photo.library_id == library.id]
    if state is not None:
        where.append(Photo.state == state)
    query = (sa.select(Photo).where(*where).order_by(Photo.created_at, Photo.id)
             .offset(offset).limit(limit))
    total = session.scalar(sa.select(sa.func.count()).where(*where)) or 0
    return Page(list(session.scalars(query)), total, offset, limit)


def delete_photo(session: Session, storage: Storage, library_id: str, photo_id: str) -> None:
    photo = access.photo(session, library_id, photo_id, Action.WRITE)
    key = photo.original_key
    library = photo.library
    session.delete(photo)
    session.flush()
    library.photo_count = session.scalar(
        sa.select(sa.func.count()).where(Photo.library_id == library.id)) or 0
    discard_unreferenced(session, storage, [key])


def queue_index(queue: TaskQueue, library_id: str) -> None:
    """Bring the library's index in step with its photos (idempotent; runs coalesce)."""
    queue.send(INDEX_LIBRARY, [library_id])
