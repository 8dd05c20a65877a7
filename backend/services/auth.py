"""Accounts, log-ins and API tokens.

Passwords are hashed with argon2 (argon2-cffi); a web log-in is a random secret in an
HttpOnly cookie whose SHA-256 is the session row's id, with a CSRF token the page sends
back on every state-changing request; API tokens are shown once and stored as SHA-256.

Failed log-ins are counted per account and per address in a sliding window, and every
attempt is recorded (committed) as a failure *before* the password is checked, then
the count decides: however many attempts arrive at once, at most the limit of them
get their password checked per window (a right password removes the record). The first
account is the administrator: a unique marker column lets one sign-up of many
concurrent ones be it. A token cannot make a token with more rights or a longer life
than its own.
"""

from __future__ import annotations

import hashlib
import secrets
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta

import sqlalchemy as sa
from argon2 import PasswordHasher
from argon2.exceptions import InvalidHashError, VerificationError
from sqlalchemy.exc import IntegrityError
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
from backend.services import passwords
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


def _invited_address(session: Session, email: str) -> bool:
    """Whether an open invite is addressed to ``email`` (its holder may sign up on an
    invitation-only install, then accepts or declines it when signed in)."""
    return session.scalar(sa.select(Invite.id).where(
        Invite.email == email.lower(), Invite.accepted_at.is_(None),
        Invite.expires_at >= now()).limit(1)) is not None


def signup(session: Session, settings: Settings, *, email: str, password: str, name: str,
           invite: str | None = None) -> User:
    """A new account. The first one is the administrator and adopts what exists.

    Of concurrent sign-ups on a fresh install, one inserts the first-account marker; the
    others' inserts hit its unique constraint, are rolled back and are signed up again
    as ordinary accounts (or refused, on an invitation-only install).
    """
    email = _email(email)
    passwords.check(password, email=email, name=name)
    password_hash = _HASHER.hash(password)
    first = user_count(session) == 0
    user = _new_user(session, settings, email=email, name=name, password_hash=password_hash,
                     invite=invite, first=first)
    if user is None:  # another sign-up became the first account meanwhile
        user = _new_user(session, settings, email=email, name=name,
                         password_hash=password_hash, invite=invite, first=False)
    assert user is not None  # only a first-account attempt gives way
    return user


def _new_user(session: Session, settings: Settings, *, email: str, name: str,
              password_hash: str, invite: str | None, first: bool) -> User | None:
    """Insert the account (the first one marked and made administrator); None if
    ``first`` and another account took the mark first (the transaction rolled back)."""
    pending = _valid_invite(session, invite)
    if (not first and settings.signup != "open" and pending is None
            and not _invited_address(session, email)):
        raise Forbidden("sign-up is by invitation only: ask a team owner for a link",
                        code="signup_closed")
    if session.scalar(sa.select(User.id).where(User.email == email)):
        raise _email_taken()
    user = User(email=email, name=" ".join(name.split())[:200] or email.split("@")[0],
                password_hash=password_hash, is_admin=first, first_account=first or None)
    session.add(user)
    try:
        session.flush()
    except IntegrityError:
        session.rollback()
        if session.scalar(sa.select(User.id).where(User.email == email)):
            raise _email_taken() from None
        if first:
            return None
        raise
    if first:  # e.g. the "Sample photos" library made before anyone signed up
        session.execute(sa.update(Library).where(Library.owner_id.is_(None),
                                                 Library.team_id.is_(None))
                        .values(owner_id=user.id))
        session.execute(sa.update(Target).where(Target.owner_id.is_(None))
                        .values(owner_id=user.id))
    if pending is not None:
        accept_invite(session, user, pending)
    return user


def _email_taken() -> Conflict:
    return Conflict("an account with this e-mail address exists: log in instead",
                    code="email_taken", details={"field": "email"})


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


def _over_limits(session: Session, settings: Settings, email: str, address: str) -> bool:
    """Whether the recorded failures (this attempt's included) pass either limit."""
    return (_recent_failures(session, settings, LoginFailure.email, email)
            > settings.login_attempts_per_account
            or _recent_failures(session, settings, LoginFailure.address, address)
            > settings.login_attempts_per_address)


def check_password(session: Session, settings: Settings, *, email: str, password: str,
                   address: str) -> User | None:
    """The account if ``password`` is its password, else None; 429 past the limits.

    The attempt is committed as a failure first and only then are the failures counted,
    so concurrent attempts cannot all see a count below the limit: the n-th attempt to
    commit counts at least n. An attempt refused by the limits stays a failure (a
    burst of guesses locks the account for the window, however the burst interleaved);
    a right password removes the account's failures.
    """
    email = email.strip().lower()
    address = address[:64]
    session.add(LoginFailure(email=email, address=address))
    session.commit()
    if _over_limits(session, settings, email, address):
        raise TooManyAttempts("too many failed log-ins: wait a few minutes and try again",
                              retry_after=settings.login_window_seconds)
    user = session.scalar(sa.select(User).where(User.email == email))
    try:
        _HASHER.verify(user.password_hash if user else _DUMMY_HASH, password)
    except (VerificationError, InvalidHashError):
        return None
    if user is None:
        return None
    if _HASHER.check_needs_rehash(user.password_hash):
        user.password_hash = _HASHER.hash(password)
    session.execute(sa.delete(LoginFailure).where(LoginFailure.email == email))
    return user


def login(session: Session, settings: Settings, *, email: str, password: str,
          address: str) -> User:
    """The account for these credentials; counts failures; 429 past the limits."""
    user = check_password(session, settings, email=email, password=password, address=address)
    if user is None:
        raise NotAuthenticated("wrong e-mail address or password", code="invalid_credentials")
    user.last_login_at = now()
    return user


def change_password(session: Session, settings: Settings, principal: Principal, *,
                    current: str, new: str, address: str, keep: str | None) -> None:
    """Set a new password (checked by the policy) after the current one, which counts
    against the log-in limits like a log-in; every session but ``keep`` (the caller's
    cookie secret, if any) ends."""
    user = session.get(User, principal.user_id)
    if check_password(session, settings, email=user.email, password=current,
                      address=address) is None:
        raise Forbidden("the current password is wrong", code="wrong_password",
                        details={"field": "current_password"})
    if new == current:
        raise InvalidInput("the new password is the current one: choose another",
                           code="weak_password", details={"field": "new_password",
                                                          "reason": "unchanged"})
    try:
        passwords.check(new, email=user.email, name=user.name)
    except InvalidInput as exc:
        exc.details["field"] = "new_password"
        raise
    user.password_hash = _HASHER.hash(new)
    end_sessions(session, user.id, keep=keep)


def end_sessions(session: Session, user_id: str, *, keep: str | None = None) -> int:
    """End every web log-in of ``user_id`` but the one of cookie secret ``keep``."""
    query = sa.delete(AuthSession).where(AuthSession.user_id == user_id)
    if keep:
        query = query.where(AuthSession.id != digest(keep))
    return session.execute(query).rowcount or 0


def revoke_tokens(session: Session, user_id: str) -> int:
    """Revoke every API token of ``user_id`` that is not revoked yet."""
    return session.execute(sa.update(ApiToken).where(ApiToken.user_id == user_id,
                                                     ApiToken.revoked_at.is_(None))
                           .values(revoked_at=now())).rowcount or 0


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
    return _principal(session, user, read_only=row.read_only, via="token",
                      expires_at=row.expires_at)


def create_token(session: Session, principal: Principal, *, name: str, read_only: bool,
                 expires_in_days: int | None) -> tuple[ApiToken, str]:
    """A new token of the caller, within what the caller's own token may (if a token)."""
    if expires_in_days is not None and not 1 <= expires_in_days <= 3650:
        raise InvalidInput("expires_in_days must be between 1 and 3650", code="invalid",
                           details={"field": "expires_in_days"})
    expires_at = now() + timedelta(days=expires_in_days) if expires_in_days else None
    _within_parent(principal, read_only=read_only, expires_at=expires_at)
    secret = TOKEN_PREFIX + secrets.token_urlsafe(32)
    row = ApiToken(user_id=principal.user_id, name=(" ".join(name.split()) or "token")[:200],
                   token_hash=digest(secret), prefix=secret[:10], read_only=read_only,
                   expires_at=expires_at)
    session.add(row)
    session.flush()
    return row, secret


def _within_parent(principal: Principal, *, read_only: bool,
                   expires_at: datetime | None) -> None:
    """A token may only create tokens with no more rights and no longer life than its own."""
    if principal.via != "token":
        return
    if principal.read_only and not read_only:
        raise Forbidden("a read-only token can only create read-only tokens",
                        code="token_exceeds_parent", details={"field": "read_only"})
    limit = principal.expires_at
    if limit is not None and (expires_at is None or expires_at > limit):
        days = (limit - now()).days
        allowed = (f"at most {days} days" if days >= 1
                   else "none: it expires in less than a day")
        raise Forbidden(f"this token expires on {limit:%Y-%m-%d %H:%M} UTC and cannot create "
                        f"a token that outlives it (expires_in_days: {allowed})",
                        code="token_exceeds_parent", details={"field": "expires_in_days"})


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
