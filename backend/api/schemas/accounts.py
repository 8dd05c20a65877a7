from __future__ import annotations

from datetime import datetime
from typing import Any

from pydantic import BaseModel, Field

from backend.api.schemas.base import RequestModel
from backend.db.models import ApiToken, Role, User


class SignupIn(RequestModel):
    email: str = Field(max_length=320)
    password: str = Field(max_length=1024)
    name: str = Field("", max_length=200)
    invite: str | None = None


class LoginIn(RequestModel):
    email: str = Field(max_length=320)
    password: str = Field(max_length=1024)


class PasswordChangeIn(RequestModel):
    current_password: str = Field(max_length=1024)
    new_password: str = Field(max_length=1024)


class SignOutEverywhereIn(RequestModel):
    revoke_tokens: bool = Field(False, description="Also revoke every API token.")


class SignedOutOut(BaseModel):
    sessions_ended: int
    tokens_revoked: int


class UserOut(BaseModel):
    id: str
    email: str
    name: str
    is_admin: bool

    @classmethod
    def of(cls, user: User) -> UserOut:
        return cls(id=user.id, email=user.email, name=user.name, is_admin=user.is_admin)


class TeamBrief(BaseModel):
    id: str
    name: str
    role: Role | None


class SessionOut(BaseModel):
    user: UserOut
    csrf_token: str | None
    teams: list[TeamBrief] = []


class StatusOut(BaseModel):
    has_users: bool
    signup: str


class TokenIn(RequestModel):
    name: str = Field(min_length=1, max_length=200)
    read_only: bool = Field(False, description="Only look and download (default: the token "
                            "can do what I can, writes too).")
    expires_in_days: int | None = Field(None, description="Days until it expires, 1 to 3650 "
                                       "(default: never).")


class TokenOut(BaseModel):
    id: str
    name: str
    prefix: str
    read_only: bool
    created_at: datetime
    expires_at: datetime | None
    revoked_at: datetime | None
    last_used_at: datetime | None
    token: str | None = Field(None, description="Only in the answer that creates it.")

    @classmethod
    def of(cls, row: ApiToken, token: str | None = None) -> TokenOut:
        return cls(id=row.id, name=row.name, prefix=row.prefix, read_only=row.read_only,
                   created_at=row.created_at, expires_at=row.expires_at,
                   revoked_at=row.revoked_at, last_used_at=row.last_used_at, token=token)


class TokenPage(BaseModel):
    items: list[TokenOut]


class TeamIn(RequestModel):
    name: str = Field(min_length=1, max_length=200)


class TeamUpdate(RequestModel):
    name: str | None = Field(None, min_length=1, max_length=200)
    max_storage_bytes: int | None = Field(None, ge=0, le=2**63 - 1)
    max_photos: int | None = Field(None, ge=0, le=2**31 - 1)
    max_concurrent_jobs: int | None = Field(None, ge=0, le=2**31 - 1)


class MemberOut(BaseModel):
    user: UserOut
    role: Role


class TeamOut(BaseModel):
    id: str
    name: str
    role: Role | None
    members: list[MemberOut]
    quotas: dict[str, int]
    usage: dict[str, int]


class TeamPage(BaseModel):
    items: list[TeamBrief]


class InviteIn(RequestModel):
    email: str | None = None
    role: Role = Role.VIEWER


class InviteOut(BaseModel):
    """A link (``id``, ``token``, ``url``, ``role``, ``expires_at``) or an invite addressed
    to an e-mail address (``id``, ``email``, ``role``, ``expires_at``), waiting for its
    holder's answer."""

    invite: dict[str, Any]


class RoleIn(RequestModel):
    role: Role


class TransferIn(RequestModel):
    user_id: str


class AuditOut(BaseModel):
    id: int
    user: UserOut | None
    action: str
    subject_type: str
    subject_id: str | None
    details: dict[str, Any]
    created_at: datetime


class AuditPage(BaseModel):
    items: list[AuditOut]


class AcceptOut(BaseModel):
    team: TeamBrief


class AcceptIn(RequestModel):
    token: str = Field(min_length=8, max_length=200)
