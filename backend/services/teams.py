"""Teams: create, rename, delete; members and roles; ownership; quotas and usage."""

from __future__ import annotations

from dataclasses import dataclass

import sqlalchemy as sa
from sqlalchemy.orm import Session

from backend.db.models import (
    Collage,
    CollageState,
    Library,
    Membership,
    Photo,
    PrintJob,
    Role,
    Team,
    User,
)
from backend.services import audit
from backend.services.access import Principal
from backend.services.errors import Conflict, Forbidden, InvalidInput, NotFound
from backend.settings import Settings


def _name(raw: str) -> str:
    name = " ".join(raw.split())
    if not name or len(name) > 200:
        raise InvalidInput("a team needs a name of 1 to 200 characters", code="invalid_name",
                           details={"field": "name"})
    return name


def team(session: Session, principal: Principal, team_id: str, *,
         need: Role | None = None) -> tuple[Team, Role | None]:
    """The team and the caller's role in it: 404 for non-members, 403 below ``need``."""
    row = session.get(Team, team_id)
    role = principal.role(team_id)
    if row is None or (role is None and not principal.is_admin):
        raise NotFound(f"no team with id {team_id!r}", code="team_not_found")
    if need is Role.OWNER and role is not Role.OWNER and not principal.is_admin:
        raise Forbidden("only the team's owners may do this", code="forbidden")
    if need is Role.EDITOR and role not in (Role.OWNER, Role.EDITOR) and not principal.is_admin:
        raise Forbidden("only the team's owners and editors may do this", code="forbidden")
    return row, role


def create(session: Session, principal: Principal, name: str) -> Team:
    row = Team(name=_name(name))
    session.add(row)
    session.flush()
    session.add(Membership(team_id=row.id, user_id=principal.user_id, role=Role.OWNER))
    audit.record(session, row.id, principal.user_id, "team.created", "team", row.id,
                 {"name": row.name})
    session.flush()
    return row


def rename(session: Session, principal: Principal, team_id: str, name: str) -> Team:
    row, _ = team(session, principal, team_id, need=Role.OWNER)
    old, row.name = row.name, _name(name)
    audit.record(session, row.id, principal.user_id, "team.renamed", "team", row.id,
                 {"from": old, "to": row.name})
    return row


def set_quotas(session: Session, principal: Principal, team_id: str, **quotas: int | None
               ) -> Team:
    if not principal.is_admin:
        raise Forbidden("only an administrator sets quotas", code="forbidden")
    row, _ = team(session, principal, team_id)
    for name, value in quotas.items():
        if value is not None and value < 0:
            raise InvalidInput(f"{name} must be >= 0", code="invalid", details={"field": name})
        setattr(row, name, value)
    audit.record(session, row.id, principal.user_id, "team.quotas", "team", row.id, quotas)
    return row


def delete(session: Session, principal: Principal, team_id: str) -> None:
    row, _ = team(session, principal, team_id, need=Role.OWNER)
    session.delete(row)


def members(session: Session, team_id: str) -> list[tuple[User, Role]]:
    rows = session.execute(sa.select(User, Membership.role).join(Membership)
                           .where(Membership.team_id == team_id).order_by(User.name))
    return [(user, Role(role)) for user, role in rows]


def _owners(session: Session, team_id: str) -> int:
    return session.scalar(sa.select(sa.func.count()).where(
        Membership.team_id == team_id, Membership.role == Role.OWNER)) or 0


def set_role(session: Session, principal: Principal, team_id: str, user_id: str,
             role: Role) -> Membership:
    team(session, principal, team_id, need=Role.OWNER)
    membership = session.get(Membership, (team_id, user_id))
    if membership is None:
        raise NotFound("no such member", code="member_not_found")
    if membership.role == Role.OWNER and role != Role.OWNER and _owners(session, team_id) == 1:
        raise Conflict("a team needs an owner: transfer ownership first", code="last_owner")
    old, membership.role = membership.role, role
    audit.record(session, team_id, principal.user_id, "member.role", "user", user_id,
                 {"from": Role(old).value, "to": role.value})
    return membership


def remove_member(session: Session, principal: Principal, team_id: str, user_id: str) -> None:
    leaving = user_id == principal.user_id
    team(session, principal, team_id, need=None if leaving else Role.OWNER)
    membership = session.get(Membership, (team_id, user_id))
    if membership is None:
        raise NotFound("no such member", code="member_not_found")
    if membership.role == Role.OWNER and _owners(session, team_id) == 1:
        raise Conflict("the last owner cannot leave: transfer ownership or delete the team",
                       code="last_owner")
    session.delete(membership)
    audit.record(session, team_id, principal.user_id, "member.left" if leaving
                 else "member.removed", "user", user_id, {})


def transfer(session: Session, principal: Principal, team_id: str, user_id: str) -> None:
    team(session, principal, team_id, need=Role.OWNER)
    target = session.get(Membership, (team_id, user_id))
    if target is None:
        raise NotFound("the new owner must be a member of the team", code="member_not_found")
    target.role = Role.OWNER
    mine = session.get(Membership, (team_id, principal.user_id))
    if mine is not None and mine.user_id != user_id:
        mine.role = Role.EDITOR
    audit.record(session, team_id, principal.user_id, "team.transferred", "user", user_id, {})


# --------------------------------------------------------------------------- quotas


@dataclass(frozen=True, slots=True)
class Quota:
    max_storage_bytes: int
    max_photos: int
    max_concurrent_jobs: int


def quota(settings: Settings, team_row: Team | None) -> Quota:
    def pick(value: int | None, default: int) -> int:
        return default if value is None else value

    return Quota(
        pick(team_row.max_storage_bytes if team_row else None, settings.quota_storage_bytes),
        pick(team_row.max_photos if team_row else None, settings.quota_photos),
        pick(team_row.max_concurrent_jobs if team_row else None, settings.quota_jobs))


def _space(library: Library) -> sa.ColumnElement[bool]:
    """Libraries in the same quota space as ``library`` (its team, or its owner's own)."""
    if library.team_id is not None:
        return Library.team_id == library.team_id
    return sa.and_(Library.owner_id == library.owner_id, Library.team_id.is_(None))


def usage(session: Session, library: Library) -> tuple[int, int]:
    """(bytes, photos) stored in ``library``'s quota space."""
    ids = sa.select(Library.id).where(_space(library))
    row = session.execute(sa.select(sa.func.coalesce(sa.func.sum(Photo.size_bytes), 0),
                                    sa.func.count(Photo.id))
                          .where(Photo.library_id.in_(ids))).one()
    return int(row[0]), int(row[1])


def active_jobs(session: Session, library: Library) -> int:
    """Queued and running jobs (collages and print renders) in ``library``'s quota space."""
    active = [CollageState.QUEUED, CollageState.RUNNING]
    ids = sa.select(Library.id).where(_space(library))
    collages = session.scalar(sa.select(sa.func.count()).where(
        Collage.library_id.in_(ids), Collage.state.in_(active))) or 0
    prints = session.scalar(sa.select(sa.func.count()).select_from(PrintJob)
                            .join(Collage, Collage.id == PrintJob.collage_id)
                            .where(Collage.library_id.in_(ids), PrintJob.state.in_(active))) or 0
    return collages + prints


def team_usage(session: Session, team_id: str) -> dict[str, int]:
    probe = Library(team_id=team_id)
    stored, photos = usage(session, probe)
    return {"storage_bytes": stored, "photos": photos, "active_jobs": active_jobs(session, probe)}
