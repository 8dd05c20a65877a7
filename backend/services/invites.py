"""Invitations to a team: links, and invites addressed to an e-mail address.

An owner invites by e-mail without learning whether the address has an account: the
same row is stored and the same answer given either way (no account is looked up). The
holder of the address, signed in now or after signing up with it, sees the invite among
theirs and accepts or declines it; nobody joins a team without saying yes.
"""

from __future__ import annotations

import secrets
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta

import sqlalchemy as sa
from sqlalchemy.orm import Session

from backend.db.models import Invite, Membership, Role, Team, User
from backend.services import audit, teams
from backend.services.access import Principal
from backend.services.auth import _email, _valid_invite, accept_invite, digest
from backend.services.errors import Conflict, NotFound

INVITE_DAYS = 7


@dataclass(frozen=True, slots=True)
class NewInvite:
    invite: Invite
    token: str


def _now() -> datetime:
    return datetime.now(UTC)


def create_link(session: Session, principal: Principal, team_id: str, role: Role
                ) -> NewInvite:
    """A link anyone may use once, within :data:`INVITE_DAYS`."""
    teams.team(session, principal, team_id, need=Role.OWNER)
    token = secrets.token_urlsafe(24)
    row = Invite(team_id=team_id, token_hash=digest(token), role=role,
                 created_by=principal.user_id,
                 expires_at=_now() + timedelta(days=INVITE_DAYS))
    session.add(row)
    audit.record(session, team_id, principal.user_id, "invite.created", "team", team_id,
                 {"role": role.value})
    session.flush()
    return NewInvite(row, token)


def invite_email(session: Session, principal: Principal, team_id: str, raw_email: str,
                 role: Role) -> Invite:
    """A pending invite for ``raw_email`` (renewed if one is pending already).

    Refused (409) only for an address of a current member, which the owner sees in the
    member list anyway; whether another address has an account is never consulted.
    """
    teams.team(session, principal, team_id, need=Role.OWNER)
    email = _email(raw_email)
    member = session.scalar(sa.select(Membership.user_id).join(User).where(
        Membership.team_id == team_id, User.email == email))
    if member is not None:
        raise Conflict(f"{email} is already a member", code="already_member",
                       details={"field": "email"})
    row = session.scalar(sa.select(Invite).where(
        Invite.team_id == team_id, Invite.email == email, Invite.accepted_at.is_(None)))
    if row is None:
        row = Invite(team_id=team_id, email=email,
                     token_hash=digest(secrets.token_urlsafe(24)))
        session.add(row)
    row.role, row.created_by = role, principal.user_id
    row.expires_at = _now() + timedelta(days=INVITE_DAYS)
    audit.record(session, team_id, principal.user_id, "invite.emailed", "team", team_id,
                 {"email": email, "role": role.value})
    session.flush()
    return row


@dataclass(frozen=True, slots=True)
class PendingInvite:
    invite: Invite
    team: Team
    invited_by: User | None


def _mine(session: Session, principal: Principal) -> sa.Select:
    email = session.scalar(sa.select(User.email).where(User.id == principal.user_id))
    return sa.select(Invite).where(Invite.email == email, Invite.accepted_at.is_(None),
                                   Invite.expires_at > _now())


def pending(session: Session, principal: Principal) -> Sequence[PendingInvite]:
    """The caller's open invites, newest first."""
    query = (_mine(session, principal).add_columns(Team, User)
             .join(Team, Team.id == Invite.team_id)
             .outerjoin(User, User.id == Invite.created_by)
             .order_by(Invite.created_at.desc()))
    return [PendingInvite(invite, team, user) for invite, team, user in session.execute(query)]


def _my_invite(session: Session, principal: Principal, invite_id: str) -> Invite:
    row = session.scalar(_mine(session, principal).where(Invite.id == invite_id))
    if row is None:
        raise NotFound("this invitation is unknown, used or expired", code="invite_not_found")
    return row


def accept_mine(session: Session, principal: Principal, invite_id: str) -> Team:
    """Join the team of one of the caller's invites."""
    row = _my_invite(session, principal, invite_id)
    accept_invite(session, session.get(User, principal.user_id), row)
    return session.get(Team, row.team_id)


def decline_mine(session: Session, principal: Principal, invite_id: str) -> None:
    row = _my_invite(session, principal, invite_id)
    audit.record(session, row.team_id, principal.user_id, "invite.declined", "user",
                 principal.user_id, {"email": row.email})
    session.delete(row)
    session.flush()


def _open(team_id: str) -> sa.Select:
    return sa.select(Invite).where(Invite.team_id == team_id, Invite.accepted_at.is_(None),
                                   Invite.expires_at > _now())


def of_team(session: Session, principal: Principal, team_id: str) -> Sequence[Invite]:
    """The team's open invites, addressed and links (owners), newest first."""
    teams.team(session, principal, team_id, need=Role.OWNER)
    return list(session.scalars(_open(team_id).order_by(Invite.created_at.desc())))


def revoke(session: Session, principal: Principal, team_id: str, invite_id: str) -> None:
    """An owner withdraws an open invite (a link stops working; an addressee no longer
    sees it)."""
    teams.team(session, principal, team_id, need=Role.OWNER)
    row = session.scalar(_open(team_id).where(Invite.id == invite_id))
    if row is None:
        raise NotFound("this invitation is unknown, used or expired", code="invite_not_found")
    audit.record(session, team_id, principal.user_id, "invite.revoked", "team", team_id,
                 {"email": row.email, "role": Role(row.role).value})
    session.delete(row)
    session.flush()


def accept_link(session: Session, principal: Principal, token: str) -> Team:
    """Join a team with an invitation link's token."""
    invite = _valid_invite(session, token)
    if invite is None or invite.email is not None:
        raise NotFound("this invitation is unknown, used or expired", code="invite_not_found")
    accept_invite(session, session.get(User, principal.user_id), invite)
    return session.get(Team, invite.team_id)
