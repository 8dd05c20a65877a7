"""Library use-cases: create, list, rename, delete; list and remove photos; queue indexing."""

from __future__ import annotations

import shutil
from collections.abc import Sequence
from dataclasses import dataclass

import sqlalchemy as sa
from sqlalchemy.orm import Session

from backend.db.models import Library, Photo, PhotoState, Role, Team, User
from backend.queue import INDEX_LIBRARY, TaskQueue
from backend.services import access, audit, shares, teams
from backend.services.access import Action, Principal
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


def create(session: Session, principal: Principal | None, name: str,
           team_id: str | None = None) -> Library:
    """A personal library of ``principal`` or, with ``team_id``, one of that team (editors)."""
    if team_id is not None:
        if principal is None:
            raise InvalidInput("a team library needs a signed-in editor", code="invalid")
        teams.team(session, principal, team_id, need=Role.EDITOR)
    library = Library(name=_clean_name(name), team_id=team_id,
                      owner_id=None if team_id or principal is None else principal.user_id)
    session.add(library)
    session.flush()
    audit.record(session, team_id, principal.user_id if principal else None,
                 "library.created", "library", library.id, {"name": library.name})
    return library


def any_library(session: Session) -> bool:
    """Whether the installation has a library (a fresh one has none)."""
    return session.scalar(sa.select(Library.id).limit(1)) is not None


def list_libraries(session: Session, principal: Principal, *, offset: int = 0,
                   limit: int = 50, team_id: str | None = None) -> Page:
    where = [access.visible_libraries(principal)]
    if team_id is not None:
        where.append(Library.team_id == team_id)
    query = (sa.select(Library).where(*where).order_by(Library.created_at.desc(), Library.id)
             .offset(offset).limit(limit))
    total = session.scalar(sa.select(sa.func.count()).select_from(Library).where(*where)) or 0
    return Page(list(session.scalars(query)), total, offset, limit)


def rename(session: Session, principal: Principal, library_id: str, name: str) -> Library:
    library = access.library(session, principal, library_id, Action.WRITE)
    old, library.name = library.name, _clean_name(name)
    audit.record(session, library.team_id, principal.user_id, "library.renamed", "library",
                 library.id, {"from": old, "to": library.name})
    session.flush()
    return library


def describe(session: Session, principal: Principal, library: Library) -> dict:
    """Owner, shares and what the caller may do, for the API."""
    if library.team_id:
        team = session.get(Team, library.team_id)
        owner = {"type": "team", "id": team.id, "name": team.name}
    else:
        user = session.get(User, library.owner_id) if library.owner_id else None
        owner = {"type": "user", "id": library.owner_id, "name": user.name if user else None}
    manage = access.library_level(session, principal, library) == "manage"
    return {"owner": owner, "shared_with": shares.of_library(session, principal, library),
            "permissions": {"write": manage and not principal.read_only,
                            "share": manage and not principal.read_only,
                            "delete": manage and not principal.read_only}}


def state_counts(session: Session, library_id: str) -> dict[str, int]:
    query = (sa.select(Photo.state, sa.func.count()).where(Photo.library_id == library_id)
             .group_by(Photo.state))
    counts = {state.value: 0 for state in PhotoState}
    counts.update({state.value: n for state, n in session.execute(query)})
    return counts


def delete(session: Session, principal: Principal, storage: Storage, settings: Settings,
           library_id: str) -> None:
    """Delete the library, its photos and collages; then the files only it used."""
    library = access.library(session, principal, library_id, Action.DELETE)
    audit.record(session, library.team_id, principal.user_id, "library.deleted", "library",
                 library.id, {"name": library.name})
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


def list_photos(session: Session, principal: Principal, library_id: str, *, offset: int = 0,
                limit: int = 100, state: PhotoState | None = None) -> Page:
    library = access.library(session, principal, library_id, Action.READ)
    where = [Photo.library_id == library.id]
    if state is not None:
        where.append(Photo.state == state)
    query = (sa.select(Photo).where(*where).order_by(Photo.created_at, Photo.id)
             .offset(offset).limit(limit))
    total = session.scalar(sa.select(sa.func.count()).where(*where)) or 0
    return Page(list(session.scalars(query)), total, offset, limit)


def delete_photo(session: Session, principal: Principal, storage: Storage, library_id: str,
                 photo_id: str) -> None:
    photo = access.photo(session, principal, library_id, photo_id, Action.WRITE)
    key = photo.original_key
    library = photo.library
    audit.record(session, library.team_id, principal.user_id, "photo.deleted", "photo",
                 photo.id, {"name": photo.original_name, "library_id": library.id})
    session.delete(photo)
    session.flush()
    library.photo_count = session.scalar(
        sa.select(sa.func.count()).where(Photo.library_id == library.id)) or 0
    discard_unreferenced(session, storage, [key])


def queue_index(queue: TaskQueue, library_id: str) -> None:
    """Bring the library's index in step with its photos (idempotent; runs coalesce)."""
    queue.send(INDEX_LIBRARY, [library_id])
