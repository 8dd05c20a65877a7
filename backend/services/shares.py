"""Sharing a library with a team, with the receiving team's consent.

Like a transfer request on GitHub or a shared drive on Google Drive, a team's content is
chosen by the team: a manager of the library who is an owner or editor of the receiving
team shares at once (they could add a library to it anyway); anyone else makes an
*offer* that the receiving team's owners accept or decline. Either side removes a share
at any time: the library's managers (stop sharing) and the receiving team's owners
(remove it from their team). Who may see and remove a share is decided in
:func:`backend.services.access.library_share`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from datetime import UTC, datetime

import sqlalchemy as sa
from sqlalchemy.orm import Session

from backend.db.models import Library, LibraryShare, Role, Team, User
from backend.services import access, audit, teams
from backend.services.access import MANAGERS, Principal
from backend.services.errors import Conflict, NotFound


@dataclass(frozen=True, slots=True)
class ShareView:
    """A share of a library into a team, as the team sees it."""

    library: Library
    offered_by: User | None
    created_at: datetime
    accepted_at: datetime | None

    @property
    def state(self) -> str:
        return "pending" if self.accepted_at is None else "active"


def _accepts_at_once(principal: Principal, team_id: str) -> bool:
    return principal.is_admin or principal.role(team_id) in MANAGERS


def offer(session: Session, principal: Principal, library: Library, team_id: str
          ) -> LibraryShare:
    """Share ``library`` (which the caller manages) with ``team_id``: active at once for
    the team's owners and editors, else an offer its owners accept. Idempotent."""
    if session.get(Team, team_id) is None:
        raise NotFound(f"no team with id {team_id!r}", code="team_not_found",
                       details={"field": "team_id"})
    if team_id == library.team_id:
        raise Conflict("the library already belongs to this team", code="own_team")
    row = session.get(LibraryShare, (library.id, team_id))
    at_once = _accepts_at_once(principal, team_id)
    if row is None:
        row = LibraryShare(library_id=library.id, team_id=team_id,
                           offered_by=principal.user_id)
        session.add(row)
    elif row.accepted_at is not None or not at_once:
        return row
    if at_once:
        row.accepted_at = datetime.now(UTC)
    action = "library.shared" if at_once else "library.share_offered"
    audit.record(session, library.team_id, principal.user_id, action, "library", library.id,
                 {"team_id": team_id})
    audit.record(session, team_id, principal.user_id, f"{action}_with_us", "library",
                 library.id, {"name": library.name})
    session.flush()
    return row


def remove(session: Session, principal: Principal, library_id: str, team_id: str) -> None:
    """Stop sharing (a manager of the library), decline an offer or remove a share from
    the team (an owner of the receiving team)."""
    row = access.library_share(session, principal, library_id, team_id)
    library = session.get(Library, library_id)
    session.delete(row)
    action = "library.unshared"
    if row.accepted_at is None:
        mine = access.library_level(session, principal, library) == "manage"
        action = "library.share_withdrawn" if mine else "library.share_declined"
    details = {"team_id": team_id, "name": library.name}
    audit.record(session, library.team_id, principal.user_id, action, "library", library_id,
                 details)
    audit.record(session, team_id, principal.user_id, action, "library", library_id,
                 details)
    session.flush()


def accept(session: Session, principal: Principal, team_id: str, library_id: str
           ) -> LibraryShare:
    """An owner of ``team_id`` accepts the offer of ``library_id``."""
    teams.team(session, principal, team_id, need=Role.OWNER)
    row = session.get(LibraryShare, (library_id, team_id))
    if row is None:
        raise NotFound("no share of this library is offered to the team",
                       code="share_not_found")
    if row.accepted_at is None:
        row.accepted_at = datetime.now(UTC)
        library = session.get(Library, library_id)
        audit.record(session, team_id, principal.user_id, "library.share_accepted",
                     "library", library_id, {"name": library.name})
        audit.record(session, library.team_id, principal.user_id, "library.share_accepted",
                     "library", library_id, {"team_id": team_id})
    session.flush()
    return row


def into_team(session: Session, principal: Principal, team_id: str) -> Sequence[ShareView]:
    """The libraries shared with ``team_id`` (members), with the pending offers (owners)."""
    _, role = teams.team(session, principal, team_id)
    query = (sa.select(LibraryShare, Library, User)
             .join(Library, Library.id == LibraryShare.library_id)
             .outerjoin(User, User.id == LibraryShare.offered_by)
             .where(LibraryShare.team_id == team_id)
             .order_by(LibraryShare.created_at, Library.name))
    if role is not Role.OWNER and not principal.is_admin:
        query = query.where(LibraryShare.accepted_at.is_not(None))
    return [ShareView(library, user, share.created_at, share.accepted_at)
            for share, library, user in session.execute(query)]


def of_library(session: Session, principal: Principal, library: Library) -> list[dict]:
    """The teams ``library`` is shared with; its managers also see the pending offers."""
    query = (sa.select(Team.id, Team.name, LibraryShare.accepted_at)
             .join(LibraryShare, LibraryShare.team_id == Team.id)
             .where(LibraryShare.library_id == library.id).order_by(Team.name))
    if access.library_level(session, principal, library) != "manage":
        query = query.where(LibraryShare.accepted_at.is_not(None))
    return [{"id": i, "name": n, "state": "pending" if at is None else "active"}
            for i, n, at in session.execute(query)]
