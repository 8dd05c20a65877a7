"""Invites addressed to an e-mail address: pending until the addressee answers."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta

import pytest
import sqlalchemy as sa

from backend.db.models import Invite, Membership, Role
from backend.services import invites
from backend.services.errors import Conflict, Forbidden, NotFound
from tests.unit.backend.services.people import person


def test_an_addressed_invite_waits_for_its_addressee(session) -> None:
    owner = person(session, "o", a=Role.OWNER)
    invitee = person(session, "i")
    other = person(session, "x")
    row = invites.invite_email(session, owner, "a", "  I@X.org ", Role.EDITOR)
    assert row.email == "i@x.org"
    assert session.get(Membership, ("a", "i")) is None
    assert [p.team.id for p in invites.pending(session, invitee)] == ["a"]
    assert invites.pending(session, other) == []
    with pytest.raises(NotFound):
        invites.accept_mine(session, other, row.id)
    with pytest.raises(NotFound):  # an addressed invite is no link
        invites.accept_link(session, other, "whatever-token")
    assert invites.accept_mine(session, invitee, row.id).id == "a"
    assert session.get(Membership, ("a", "i")).role == Role.EDITOR
    with pytest.raises(NotFound):  # used
        invites.accept_mine(session, invitee, row.id)
    with pytest.raises(Conflict):  # a member already
        invites.invite_email(session, owner, "a", "i@x.org", Role.VIEWER)


def test_inviting_again_renews_one_row_and_known_or_unknown_look_the_same(session) -> None:
    owner = person(session, "o", a=Role.OWNER)
    person(session, "known")
    first = invites.invite_email(session, owner, "a", "known@x.org", Role.VIEWER)
    again = invites.invite_email(session, owner, "a", "known@x.org", Role.EDITOR)
    assert first.id == again.id and again.role == Role.EDITOR
    stranger = invites.invite_email(session, owner, "a", "nobody@x.org", Role.EDITOR)
    columns = ("team_id", "role", "created_by", "accepted_at")
    assert [getattr(again, c) for c in columns] == [getattr(stranger, c) for c in columns]
    assert session.scalar(sa.select(sa.func.count()).select_from(Invite)) == 2


def test_declined_and_expired_invites_are_gone(session) -> None:
    owner = person(session, "o", a=Role.OWNER)
    invitee = person(session, "i")
    row = invites.invite_email(session, owner, "a", "i@x.org", Role.VIEWER)
    invites.decline_mine(session, invitee, row.id)
    assert invites.pending(session, invitee) == []
    assert session.get(Membership, ("a", "i")) is None
    late = invites.invite_email(session, owner, "a", "i@x.org", Role.VIEWER)
    late.expires_at = datetime.now(UTC) - timedelta(seconds=1)
    session.flush()
    assert invites.pending(session, invitee) == []
    with pytest.raises(NotFound):
        invites.accept_mine(session, invitee, late.id)


def test_only_owners_invite(session) -> None:
    editor = person(session, "e", a=Role.EDITOR)
    with pytest.raises(Forbidden):
        invites.invite_email(session, editor, "a", "i@x.org", Role.VIEWER)


def test_an_invite_runs_the_same_statements_for_known_and_unknown_addresses(session) -> None:
    """Nothing about the address is looked up: the SQL an invite runs (its statements,
    parameters aside) is the same whether or not an account holds the address, so
    neither the answer nor its timing can tell them apart."""
    owner = person(session, "o", a=Role.OWNER)
    person(session, "known")
    engine = session.get_bind()

    def statements(email: str) -> list[str]:
        seen: list[str] = []

        def record(conn, cursor, statement, parameters, context, executemany) -> None:
            seen.append(statement)

        sa.event.listen(engine, "before_cursor_execute", record)
        try:
            invites.invite_email(session, owner, "a", email, Role.VIEWER)
            session.flush()
        finally:
            sa.event.remove(engine, "before_cursor_execute", record)
        return seen

    statements("warm-up@x.org")
    known, unknown = statements("known@x.org"), statements("nobody@x.org")
    assert known == unknown and known
