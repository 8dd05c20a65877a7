"""THE access policy: every route, event stream and download loads its resource here.

Until accounts and teams exist (issue #6) an install has one implicit user who
may do everything; what this module already fixes is the shape: a resource is
loaded *through* the policy with the action wanted, and one that does not exist
(or, later, that the caller may not see) is a :class:`NotFound`, never a hint
that it exists.
"""

from __future__ import annotations

import enum
from typing import TypeVar

from sqlalchemy.orm import Session

from backend.db.models import Collage, Library, Photo, PrintJob, Target
from backend.services.errors import NotFound


class Action(enum.StrEnum):
    READ = "read"
    USE = "use"  # make collages from a library
    WRITE = "write"  # upload, rename, delete photos
    DELETE = "delete"


_M = TypeVar("_M", Library, Collage, Photo, Target, PrintJob)

_NAMES = {Library: "library", Collage: "collage", Photo: "image", Target: "target",
          PrintJob: "print"}


def _load(session: Session, model: type[_M], ident: str, action: Action) -> _M:
    row = session.get(model, ident)
    if row is None or not allowed(row, action):
        noun = _NAMES[model]
        msg = f"no {noun} with id {ident!r}"
        raise NotFound(msg, code=f"{noun}_not_found")
    return row


def allowed(resource: object, action: Action) -> bool:
    """Whether the caller may apply ``action`` to ``resource`` (single-user install: yes)."""
    return True


def library(session: Session, library_id: str, action: Action = Action.READ) -> Library:
    return _load(session, Library, library_id, action)


def collage(session: Session, collage_id: str, action: Action = Action.READ) -> Collage:
    return _load(session, Collage, collage_id, action)


def target(session: Session, target_id: str, action: Action = Action.READ) -> Target:
    return _load(session, Target, target_id, action)


def photo(session: Session, library_id: str, photo_id: str,
          action: Action = Action.READ) -> Photo:
    lib = library(session, library_id, Action.READ if action is Action.READ else Action.WRITE)
    row = session.get(Photo, photo_id)
    if row is None or row.library_id != lib.id:
        msg = f"no image with id {photo_id!r} in library {library_id!r}"
        raise NotFound(msg, code="image_not_found")
    return row
