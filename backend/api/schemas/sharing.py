"""Consent: shares offered to a team, invites addressed to the signed-in person."""

from __future__ import annotations

from datetime import datetime
from typing import Literal

from pydantic import BaseModel

from backend.api.schemas.accounts import TeamBrief, UserOut
from backend.db.models import Invite, Role
from backend.services.invites import PendingInvite
from backend.services.shares import ShareView


class SharedLibrary(BaseModel):
    id: str
    name: str
    photo_count: int


class ShareOut(BaseModel):
    """A library shared with the team: ``pending`` until an owner of the team accepts."""

    library: SharedLibrary
    state: Literal["pending", "active"]
    offered_by: UserOut | None
    created_at: datetime
    accepted_at: datetime | None

    @classmethod
    def of(cls, view: ShareView) -> ShareOut:
        lib = view.library
        return cls(library=SharedLibrary(id=lib.id, name=lib.name, photo_count=lib.photo_count),
                   state=view.state, created_at=view.created_at, accepted_at=view.accepted_at,
                   offered_by=UserOut.of(view.offered_by) if view.offered_by else None)


class SharePage(BaseModel):
    items: list[ShareOut]


class PendingInviteOut(BaseModel):
    """An invitation addressed to the caller's e-mail address."""

    id: str
    team: TeamBrief
    role: Role
    invited_by: UserOut | None
    created_at: datetime
    expires_at: datetime

    @classmethod
    def of(cls, pending: PendingInvite) -> PendingInviteOut:
        row = pending.invite
        return cls(id=row.id, team=TeamBrief(id=pending.team.id, name=pending.team.name,
                                             role=None),
                   role=row.role, created_at=row.created_at, expires_at=row.expires_at,
                   invited_by=UserOut.of(pending.invited_by) if pending.invited_by else None)


class PendingInvitePage(BaseModel):
    items: list[PendingInviteOut]


class TeamInviteOut(BaseModel):
    """An open invite of the team: addressed (``email``) or a link (``email`` null)."""

    id: str
    email: str | None
    role: Role
    created_at: datetime
    expires_at: datetime

    @classmethod
    def of(cls, row: Invite) -> TeamInviteOut:
        return cls(id=row.id, email=row.email, role=row.role, created_at=row.created_at,
                   expires_at=row.expires_at)


class TeamInvitePage(BaseModel):
    items: list[TeamInviteOut]
