"""Accounts, log-ins and API tokens.

Passwords are hashed with argon2 (argon2-cffi); a web log-in is a random secret in an
HttpOnly cookie whose SHA-256 is the session row's id, with a CSRF token the page sends
back on every state-changing request; API tokens are shown once and stored as SHA-256.
Failed log-ins are counted per account and per address in a sliding window.
"""

from __future__ import annotations

import hashlib
import secrets
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta

import sqlalchemy as sa
from argon2 import PasswordHasher
from argon2.exceptions import InvalidHashError, VerificationError
from sqlalchemy.orm import Session

from backend.db.models import (
    ApiToken,
    AuthSession,
    Invite,
    Library,
    LoginFailure,
    Membership,
    Role,
    Target,
    Team,
    User,
)
from backend.services.access import Principal
from backend.services.errors import (
    Conflict,
    Forbidden,
    InvalidInput,
    NotAuthenticated,
    NotFound,
    TooManyAttempts,
)
from backend.settings import Settings

_HASHER = PasswordHasher()
MIN_PASSWORD = 10
TOKEN_PREFIX = "pct_"
#: Verified against when the account does not exist, so that timing tells nothing.
_DUMMY_HASH = _HASHER.hash("not a real password, only for timing")


def now() -> datetime:
    return datetime.now(UTC)


def digest(secret: str) -> str:
    return hashlib.sha256(secret.encode()).hexdigest()


def _email(raw: str) -> str:
    email = raw.strip().lower()
    if "@" not in email or len(email) > 320 or email.startswith("@") or email.endswith("@"):
        raise InvalidInput("enter a valid e-mail address", code="invalid_email",
                           details={"field": "email"})
    return email


def user_count(session: Session) -> int:
    return session.scalar(sa.select(sa.func.count()).select_from(User)) or 0


def _valid_invite(session: Session, token: str | None) -> Invite | None:
    if not token:
        return None
    invite = session.scalar(sa.select(Invite).where(Invite.token_hash == digest(token)))
    if invite is None or invite.accepted_at is not None or invite.expires_at < now():
        return None
    return invite


def signup(session: Session, settings: Settings, *, email: str, password: str, name: str,
           invite: str | None = None) -> User:
    """A new account. The first one is the administrator and adopts what exists."""
    email = _email(email)
    if len(password) < MIN_PASSWORD:
        msg = f"the password needs at least {MIN_PASSWORD} characters"
        raise InvalidInput(msg, code="weak_password", details={"field": "password"})
    first = user_count(session) == 0
    pending = _valid_invite(session, invite)
    if not first and settings.signup != "open" and pending is None:
        raise Forbidden("sign-up is by invitation only: ask a team owner for a link",
                        code="signup_closed")
    if session.scalar(sa.select(User.id).where(User.email == email)):
        raise Conflict("an account with this e-mail address exists: log in instead",
                       code="email_taken", details={"field": "email"})
    user = User(email=email, name=" ".join(name.split())[:200] or email.split("@")[0],
                password_hash=_HASHER.hash(password), is_admin=first)
    session.add(user)
    session.flush()
    if first:  # e.g. the "Sample photos" library made before anyone signed up
        session.execute(sa.update(Library).where(Library.owner_id.is_(None),
                                                 Library.team_id.is_(None))
                        .values(owner_id=user.id))
        session.execute(sa.update(Target).where(Target.owner_id.is_(None))
                        .values(owner_id=user.id))
    if pending is not None:
        accept_invite(session, user, pending)
    return user


def accept_invite(session: Session, user: User, invite: Invite) -> Membership:
    from backend.services import audit

    existing = session.get(Membership, (invite.team_id, user.id))
    invite.accepted_at = now()
    if existing is not None:
        return existing
    membership = Membership(team_id=invite.team_id, user_id=user.id, role=invite.role)
    session.add(membership)
    session.flush()
    audit.record(session, invite.team_id, user.id, "member.joined", "user", user.id,
                 {"role": invite.role.value, "via": "invite"})
    return membership


def _recent_failures(session: Session, settings: Settings, column, value: str) -> int:
    since = now() - timedelta(seconds=settings.login_window_seconds)
    return session.scalar(sa.select(sa.func.count()).where(
        column == value, LoginFailure.created_at >= since)) or 0


def login(session: Session, settings: Settings, *, email: str, password: str,
          address: str) -> User:
    """The account for these credentials; counts failures; 429 past the limits."""
    email = email.strip().lower()
    if (_recent_failures(session, settings, LoginFailure.email, email)
            >= settings.login_attempts_per_account
            or _recent_failures(session, settings, LoginFailure.address, address)
            >= settings.login_attempts_per_address):
        raise TooManyAttempts("too many failed log-ins: wait a few minutes and try again",
                              retry_after=settings.login_window_seconds)
    user = session.scalar(sa.select(User).where(User.email == email))
    try:
        _HASHER.verify(user.password_hash if user else _DUMMY_HASH, password)
        ok = user is not None
    except (VerificationError, InvalidHashError):
        ok = False
    if not ok:
        session.add(LoginFailure(email=email, address=address[:64]))
        session.commit()
        raise NotAuthenticated("wrong e-mail address or password", code="invalid_credentials")
    if _HASHER.check_needs_rehash(user.password_hash):
        user.password_hash = _HASHER.hash(password)
    user.last_login_at = now()
    session.execute(sa.delete(LoginFailure).where(LoginFailure.email == email))
    return user


@dataclass(frozen=True, slots=True)
class NewSession:
    secret: str
    csrf_token: str
    expires_at: datetime


def start_session(session: Session, settings: Settings, user: User) -> NewSession:
    secret = secrets.token_urlsafe(32)
    csrf = secrets.token_urlsafe(24)
    expires = now() + timedelta(days=settings.session_days)
    session.add(AuthSession(id=digest(secret), user_id=user.id, csrf_token=csrf,
                            expires_at=expires))
    return NewSession(secret, csrf, expires)


def end_session(session: Session, secret: str) -> None:
    session.execute(sa.delete(AuthSession).where(AuthSession.id == digest(secret)))


def _principal(session: Session, user: User, **extra) -> Principal:
    roles = {team_id: Role(role) for team_id, role in session.execute(
        sa.select(Membership.team_id, Membership.role).where(Membership.user_id == user.id))}
    return Principal(user_id=user.id, is_admin=user.is_admin, roles=roles, **extra)


def from_session(session: Session, secret: str) -> Principal | None:
    row = session.get(AuthSession, digest(secret))
    if row is None or row.expires_at < now():
        return None
    user = session.get(User, row.user_id)
    return _principal(session, user, csrf_token=row.csrf_token, via="session") if user else None


def from_token(session: Session, token: str) -> Principal | None:
    found = session.execute(sa.select(ApiToken, User).join(User, User.id == ApiToken.user_id)
                            .where(ApiToken.token_hash == digest(token))).first()
    if found is None:
        return None
    row, user = found
    if row.revoked_at is not None or (row.expires_at and row.expires_at < now()):
        return None
    if row.last_used_at is None or now() - row.last_used_at > timedelta(minutes=1):
        row.last_used_at = now()
        session.commit()
    return _principal(session, user, read_only=row.read_only, via="token")


def create_token(session: Session, principal: Principal, *, name: str, read_only: bool,
                 expires_in_days: int | None) -> tuple[ApiToken, str]:
    secret = TOKEN_PREFIX + secrets.token_urlsafe(32)
    if expires_in_days is not None and not 1 <= expires_in_days <= 3650:
        raise InvalidInput("expires_in_days must be between 1 and 3650", code="invalid",
                           details={"field": "expires_in_days"})
    row = ApiToken(user_id=principal.user_id, name=(" ".join(name.split()) or "token")[:200],
                   token_hash=digest(secret), prefix=secret[:10], read_only=read_only,
                   expires_at=now() + timedelta(days=expires_in_days)
                   if expires_in_days else None)
    session.add(row)
    session.flush()
    return row, secret


def list_tokens(session: Session, principal: Principal) -> list[ApiToken]:
    return list(session.scalars(sa.select(ApiToken).where(ApiToken.user_id == principal.user_id)
                                .order_by(ApiToken.created_at.desc())))


def revoke_token(session: Session, principal: Principal, token_id: str) -> None:
    row = session.get(ApiToken, token_id)
    if row is None or row.user_id != principal.user_id:
        raise NotFound(f"no token with id {token_id!r}", code="token_not_found")
    row.revoked_at = row.revoked_at or now()


def teams_of(session: Session, principal: Principal) -> list[tuple[Team, Role]]:
    rows = session.execute(sa.select(Team, Membership.role).join(Membership)
                           .where(Membership.user_id == principal.user_id)
                           .order_by(Team.name))
    return [(team, Role(role)) for team, role in rows]
