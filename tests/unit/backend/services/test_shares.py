"""The consent rules of sharing and of the team a collage is made in, on a real SQLite."""

from __future__ import annotations

from datetime import UTC, datetime

import pytest
import sqlalchemy as sa
from sqlalchemy.orm import Session

from backend.db.models import AuditEntry, Library, LibraryShare, Role
from backend.services import access, shares
from backend.services.access import Principal
from backend.services.errors import Conflict, Forbidden, NotFound
from tests.unit.backend.services.people import person
from tests.unit.backend.services.rows import library


def accepted_share(session: Session, lib: Library, team_id: str) -> None:
    session.add(LibraryShare(library_id=lib.id, team_id=team_id, accepted_at=datetime.now(UTC)))
    session.flush()


def test_a_collage_is_made_in_the_team_the_creator_uses_the_library_through(session) -> None:
    member = person(session, "m", b=Role.VIEWER)
    through = person(session, "t", z=Role.VIEWER, a=Role.VIEWER, c=Role.EDITOR)
    owner = person(session, "o")
    lib = library(session, team="b")
    for team_id in ("z", "a"):
        accepted_share(session, lib, team_id)
    session.add(LibraryShare(library_id=lib.id, team_id="c"))  # an offer: grants nothing
    session.flush()
    assert access.collage_team(session, member, lib) == "b"
    assert access.collage_team(session, through, lib) == "a"  # the first by id
    mine = library(session, owner="o")
    assert access.collage_team(session, owner, mine) is None
    admin = Principal(user_id="admin", is_admin=True)
    assert access.collage_team(session, admin, lib) == "b"


def test_an_offer_grants_nothing_until_accepted(session) -> None:
    viewer = person(session, "v", a=Role.VIEWER)
    sharer = person(session, "s")
    lib = library(session, owner="s")
    offer = shares.offer(session, sharer, lib, "a")
    assert offer.accepted_at is None
    with pytest.raises(NotFound):
        access.library(session, viewer, lib.id)
    assert session.scalar(sa.select(sa.func.count()).select_from(Library)
                          .where(access.visible_libraries(viewer))) == 0
    assert shares.into_team(session, viewer, "a") == []  # only owners see offers
    with pytest.raises(Forbidden):
        shares.accept(session, viewer, "a", lib.id)
    owner = person(session, "o", a=Role.OWNER)
    assert [v.state for v in shares.into_team(session, owner, "a")] == ["pending"]
    shares.accept(session, owner, "a", lib.id)
    assert access.library(session, viewer, lib.id) is lib


def test_owners_and_editors_of_the_team_share_at_once_and_offers_are_idempotent(session) -> None:
    editor = person(session, "e", a=Role.EDITOR)
    viewer = person(session, "v", a=Role.VIEWER)
    theirs = library(session, owner="v")
    first = shares.offer(session, viewer, theirs, "a")
    again = shares.offer(session, viewer, theirs, "a")
    assert first is again and again.accepted_at is None
    offered = session.scalar(sa.select(sa.func.count()).where(
        AuditEntry.action == "library.share_offered_with_us"))
    assert offered == 1
    mine = library(session, owner="e")
    assert shares.offer(session, editor, mine, "a").accepted_at is not None
    team_lib = library(session, team="a")
    with pytest.raises(Conflict):
        shares.offer(session, editor, team_lib, "a")
    with pytest.raises(NotFound):
        shares.offer(session, editor, mine, "no-such-team")


def test_who_may_remove_a_share(session) -> None:
    sharer = person(session, "s")
    owner = person(session, "o", a=Role.OWNER)
    viewer = person(session, "v", a=Role.VIEWER)
    stranger = person(session, "x", other=Role.OWNER)
    lib = library(session, owner="s")
    accepted_share(session, lib, "a")
    assert access.library_share(session, sharer, lib.id, "a").team_id == "a"
    assert access.library_share(session, owner, lib.id, "a").team_id == "a"
    with pytest.raises(Forbidden):  # sees the library, may not remove its share
        access.library_share(session, viewer, lib.id, "a")
    with pytest.raises(NotFound):
        access.library_share(session, stranger, lib.id, "a")
    with pytest.raises(NotFound):  # an owner of another team cannot remove a share into it
        access.library_share(session, stranger, lib.id, "other")
    shares.remove(session, owner, lib.id, "a")
    with pytest.raises(NotFound):
        access.library(session, viewer, lib.id)
