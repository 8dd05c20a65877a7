"""THE access policy: every route, event stream and download loads its resource here.

A caller is a :class:`Principal` (a signed-in person or an API token, with their team
roles). A resource the caller may not see answers :class:`NotFound` (never a hint that
it exists); one they may see but not change answers :class:`Forbidden`.

- Libraries belong to a person (``owner_id``) or a team (``team_id``). The owner, and a
  team's owners and editors, *manage* it (upload, delete photos, rename, delete,
  share); a team's viewers and members of teams it is shared with may *read* and *use*
  it in collages. A share counts once the receiving team accepted it (see
  :mod:`backend.services.shares`); a pending offer grants nothing.
- A share is seen and removed by the library's managers and by the receiving team's
  owners; members of the receiving team who see the library may not remove it (403).
- Collages are visible to their creator and to the members of the team they were made
  in (:func:`collage_team`: the library's own team, or the team it is shared with that
  the creator used it through). So the sharer does not see what the receiving team makes
  unless they belong to that team. The creator and that team's owners and editors may
  cancel them and ask for print renders of them (``Action.WRITE``; a print also needs
  ``USE`` of the library).
- Targets are visible to their owner and to whoever may see a collage made from them;
  only their owner deletes them (the others who see one get 403).
- A collage is deleted by whoever may cancel it (its creator, the team's owners and
  editors); viewers get 403.
- Administrators may do everything. A read-only token may only read.
"""

from __future__ import annotations

import enum
from collections.abc import Mapping
from dataclasses import dataclass, field
from datetime import datetime

import sqlalchemy as sa
from sqlalchemy.orm import Session

from backend.db.models import Collage, Library, LibraryShare, Photo, PrintJob, Role, Target
from backend.services.errors import Forbidden, NotFound

MANAGERS = frozenset({Role.OWNER, Role.EDITOR})


class Action(enum.StrEnum):
    READ = "read"
    USE = "use"  # make collages from a library
    WRITE = "write"  # upload, rename, delete photos; cancel a collage
    DELETE = "delete"
    SHARE = "share"


_READING = frozenset({Action.READ, Action.USE})


@dataclass(frozen=True)
class Principal:
    """Who is asking: a person's id, whether an administrator, their roles by team id."""

    user_id: str
    is_admin: bool = False
    roles: Mapping[str, Role] = field(default_factory=dict)
    read_only: bool = False
    csrf_token: str | None = None
    via: str = "session"
    #: When the API token speaking expires (None: a session, or a token that does not).
    expires_at: datetime | None = None

    def role(self, team_id: str | None) -> Role | None:
        return self.roles.get(team_id) if team_id else None


def _hidden(noun: str, ident: str) -> NotFound:
    return NotFound(f"no {noun} with id {ident!r}", code=f"{noun}_not_found")


def _enforce(level: str | None, noun: str, ident: str, action: Action) -> None:
    """None (invisible) -> 404; reading needs any level, everything else ``"manage"``."""
    if level is None:
        raise _hidden(noun, ident)
    if action not in _READING and level != "manage":
        raise Forbidden(f"you may see this {noun} but not {action.value} it", code="forbidden")


# --------------------------------------------------------------------------- libraries


_ACCEPTED = LibraryShare.accepted_at.is_not(None)


def shared_teams(session: Session, library_id: str) -> set[str]:
    """The teams that accepted a share of the library."""
    return set(session.scalars(sa.select(LibraryShare.team_id)
                               .where(LibraryShare.library_id == library_id, _ACCEPTED)))


def library_level(session: Session, principal: Principal, library: Library) -> str | None:
    """``"manage"``, ``"read"`` or None (not visible)."""
    if principal.is_admin or library.owner_id == principal.user_id:
        return "manage"
    role = principal.role(library.team_id)
    if role in MANAGERS:
        return "manage"
    if role is not None:
        return "read"
    if shared_teams(session, library.id) & set(principal.roles):
        return "read"
    return None


def library(session: Session, principal: Principal, library_id: str,
            action: Action = Action.READ) -> Library:
    row = session.get(Library, library_id)
    _enforce(library_level(session, principal, row) if row else None, "library", library_id,
             action)
    return row


def visible_libraries(principal: Principal) -> sa.ColumnElement[bool]:
    """A WHERE clause: the libraries the caller may see."""
    if principal.is_admin:
        return sa.true()
    teams = list(principal.roles)
    shared = sa.select(LibraryShare.library_id).where(LibraryShare.team_id.in_(teams),
                                                      _ACCEPTED)
    return sa.or_(Library.owner_id == principal.user_id, Library.team_id.in_(teams),
                  Library.id.in_(shared))


def library_share(session: Session, principal: Principal, library_id: str, team_id: str
                  ) -> LibraryShare:
    """A share (or offer) the caller may remove: a manager of the library, an owner of the
    receiving team. Others who see the library get 403, everyone else 404."""
    row = session.get(LibraryShare, (library_id, team_id))
    lib = session.get(Library, library_id)
    level = library_level(session, principal, lib) if lib else None
    if row is not None and (level == "manage" or principal.role(team_id) is Role.OWNER):
        return row
    if level is None:
        raise _hidden("library", library_id)
    if row is None:
        raise NotFound("the library is not shared with this team", code="share_not_found")
    raise Forbidden("only the library's managers and the team's owners may remove a share",
                    code="forbidden")


def photo(session: Session, principal: Principal, library_id: str, photo_id: str,
          action: Action = Action.READ) -> Photo:
    lib = library(session, principal, library_id, action)
    row = session.get(Photo, photo_id)
    if row is None or row.library_id != lib.id:
        msg = f"no image with id {photo_id!r} in library {library_id!r}"
        raise NotFound(msg, code="image_not_found")
    return row


# --------------------------------------------------------------------------- collages


def collage_team(session: Session, principal: Principal, library: Library) -> str | None:
    """The team a new collage of ``principal`` from ``library`` is made in (and seen by).

    The library's own team if the caller belongs to it (or is an administrator), else the
    first team, by id, that accepted a share of it and that the caller belongs to; None
    for a personal library used by its owner.
    """
    if library.team_id is not None and (principal.role(library.team_id) is not None
                                        or principal.is_admin):
        return library.team_id
    through = sorted(shared_teams(session, library.id) & set(principal.roles))
    return through[0] if through else None


def collage_level(session: Session, principal: Principal, job: Collage) -> str | None:
    if principal.is_admin or job.created_by == principal.user_id:
        return "manage"
    role = principal.role(job.team_id)
    if role in MANAGERS:
        return "manage"
    return "read" if role is not None else None


def collage(session: Session, principal: Principal, collage_id: str,
            action: Action = Action.READ) -> Collage:
    row = session.get(Collage, collage_id)
    _enforce(collage_level(session, principal, row) if row else None, "collage", collage_id,
             action)
    return row


def visible_collages(principal: Principal) -> sa.ColumnElement[bool]:
    if principal.is_admin:
        return sa.true()
    return sa.or_(Collage.created_by == principal.user_id,
                  Collage.team_id.in_(list(principal.roles)))


def print_job(session: Session, principal: Principal, print_id: str) -> PrintJob:
    row = session.get(PrintJob, print_id)
    if row is None:
        raise _hidden("print", print_id)
    collage(session, principal, row.collage_id)
    return row


# --------------------------------------------------------------------------- targets


def target(session: Session, principal: Principal, target_id: str,
           action: Action = Action.READ) -> Target:
    row = session.get(Target, target_id)
    if row is None:
        raise _hidden("target", target_id)
    if principal.is_admin or row.owner_id == principal.user_id:
        return row
    used = session.scalars(sa.select(Collage).where(Collage.target_id == row.id,
                                                    visible_collages(principal)).limit(1))
    if used.first() is None:
        raise _hidden("target", target_id)
    if action not in _READING:
        raise Forbidden("only the person who uploaded this target may delete it",
                        code="forbidden")
    return row


def visible_targets(principal: Principal) -> sa.ColumnElement[bool]:
    return sa.true() if principal.is_admin else Target.owner_id == principal.user_id
