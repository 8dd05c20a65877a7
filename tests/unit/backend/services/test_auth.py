"""Token rules of backend.services.auth: a token creates no token with more rights or a
longer life than its own (a session may create any)."""

from __future__ import annotations

from collections.abc import Iterator
from datetime import UTC, datetime, timedelta

import pytest
from sqlalchemy.orm import Session

from backend.db.models import Base, User
from backend.db.session import create_engine_for, session_factory
from backend.services import auth
from backend.services.access import Principal
from backend.services.errors import Forbidden, InvalidInput


@pytest.fixture
def session() -> Iterator[Session]:
    engine = create_engine_for("sqlite://")
    Base.metadata.create_all(engine)
    with session_factory(engine)() as session:
        session.add(User(id="u1", email="u@example.com", name="U", password_hash="x"))
        session.flush()
        yield session
    engine.dispose()


def token_principal(*, read_only: bool = False, days: float | None = None) -> Principal:
    expires = datetime.now(UTC) + timedelta(days=days) if days is not None else None
    return Principal(user_id="u1", via="token", read_only=read_only, expires_at=expires)


def make(session: Session, principal: Principal, *, read_only: bool = False,
         days: int | None = None):
    return auth.create_token(session, principal, name="child", read_only=read_only,
                             expires_in_days=days)[0]


@pytest.mark.parametrize(("read_only", "days"), [(False, None), (True, None), (False, 3650)])
def test_a_session_creates_any_token(session: Session, read_only: bool, days) -> None:
    row = make(session, Principal(user_id="u1", via="session"), read_only=read_only, days=days)
    assert row.read_only is read_only and (row.expires_at is None) is (days is None)


def test_a_read_only_token_creates_only_read_only_tokens(session: Session) -> None:
    reader = token_principal(read_only=True)
    with pytest.raises(Forbidden, match="read-only token can only create read-only") as info:
        make(session, reader)
    assert info.value.code == "token_exceeds_parent"
    assert make(session, reader, read_only=True).read_only


@pytest.mark.parametrize("days", [None, 10, 11, 3650])
def test_an_expiring_token_creates_nothing_that_outlives_it(session: Session, days) -> None:
    parent = token_principal(days=10)
    with pytest.raises(Forbidden, match="at most 9 days") as info:
        make(session, parent, days=days)
    assert info.value.details == {"field": "expires_in_days"}


@pytest.mark.parametrize("days", [1, 9])
def test_an_expiring_token_creates_shorter_tokens(session: Session, days: int) -> None:
    parent = token_principal(days=10)
    row = make(session, parent, days=days)
    assert row.expires_at <= parent.expires_at


def test_a_lasting_read_write_token_creates_any_token(session: Session) -> None:
    assert make(session, token_principal()).expires_at is None
    assert make(session, token_principal(), read_only=True, days=5).read_only


def test_the_expiry_range_is_checked_first(session: Session) -> None:
    with pytest.raises(InvalidInput, match="between 1 and 3650"):
        make(session, token_principal(days=10), days=0)
