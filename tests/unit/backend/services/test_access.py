"""THE access policy (services.access): who may see and change libraries, photos,
collages, prints and targets; the per-row checks and the WHERE clauses of the lists
agree. Shares and the team a collage is made in: see test_shares.py."""

from __future__ import annotations

from datetime import UTC, datetime

import pytest
import sqlalchemy as sa
from sqlalchemy.orm import Session

from backend.db.models import Collage, Library, LibraryShare, PrintJob, Role, Target
from backend.services import access
from backend.services.access import Action, Principal
from backend.services.errors import Forbidden, NotFound
from tests.unit.backend.services import rows
from tests.unit.backend.services.people import person

ADMIN = Principal(user_id="admin", is_admin=True)


@pytest.fixture
def world(session: Session) -> dict:
    """Team ``a``'s library, shared with ``b`` (accepted) and offered to ``c``; ``s``'s
    own library; people with every role."""
    people = {
        "s": person(session, "s"),
        "owner": person(session, "owner", a=Role.OWNER),
        "editor": person(session, "editor", a=Role.EDITOR),
        "viewer": person(session, "viewer", a=Role.VIEWER),
        "through": person(session, "through", b=Role.VIEWER),
        "offered": person(session, "offered", c=Role.OWNER),
        "stranger": person(session, "stranger", d=Role.OWNER),
        "admin": ADMIN,
    }
    team_lib = rows.library(session, team="a")
    session.add_all([LibraryShare(library_id=team_lib.id, team_id="b",
                                  accepted_at=datetime.now(UTC)),
                     LibraryShare(library_id=team_lib.id, team_id="c")])
    own = rows.library(session, owner="s")
    session.flush()
    return {"people": people, "team": team_lib, "own": own}


LIBRARY_LEVELS = {  # who: (team a's library, s's own library)
    "s": (None, "manage"),
    "owner": ("manage", None),
    "editor": ("manage", None),
    "viewer": ("read", None),
    "through": ("read", None),  # an accepted share
    "offered": (None, None),  # an offer grants nothing
    "stranger": (None, None),
    "admin": ("manage", "manage"),
}


@pytest.mark.parametrize("who", LIBRARY_LEVELS)
def test_who_sees_and_manages_a_library_and_the_list_agrees(session: Session, world,
                                                           who: str) -> None:
    principal = world["people"][who]
    levels = tuple(access.library_level(session, principal, world[lib])
                   for lib in ("team", "own"))
    assert levels == LIBRARY_LEVELS[who]
    listed = set(session.scalars(sa.select(Library.id)
                                 .where(access.visible_libraries(principal))))
    assert listed == {world[lib].id for lib, level in zip(("team", "own"), levels,
                                                          strict=True) if level}


@pytest.mark.parametrize("who", LIBRARY_LEVELS)
def test_reading_needs_any_level_changing_needs_manage_and_the_unseen_is_not_found(
        session: Session, world, who: str) -> None:
    principal = world["people"][who]
    level = LIBRARY_LEVELS[who][0]
    lib_id = world["team"].id
    for action in Action:
        if level is None:
            with pytest.raises(NotFound) as hidden:
                access.library(session, principal, lib_id, action)
            assert hidden.value.code == "library_not_found"
        elif level == "read" and action not in (Action.READ, Action.USE):
            with pytest.raises(Forbidden):
                access.library(session, principal, lib_id, action)
        else:
            assert access.library(session, principal, lib_id, action) is world["team"]


def test_a_missing_library_and_a_hidden_one_answer_alike(session: Session, world) -> None:
    stranger = world["people"]["stranger"]
    with pytest.raises(NotFound) as hidden:
        access.library(session, stranger, world["team"].id)
    with pytest.raises(NotFound) as missing:
        access.library(session, stranger, "no-such-library")
    assert hidden.value.code == missing.value.code == "library_not_found"


def test_a_photo_is_found_only_in_its_own_library(session: Session, world) -> None:
    owner, viewer = world["people"]["owner"], world["people"]["viewer"]
    other = rows.library(session, team="a")
    theirs = rows.photo(session, other, 1)
    assert access.photo(session, viewer, other.id, theirs.id) is theirs
    with pytest.raises(NotFound) as elsewhere:  # seen, but not in this library
        access.photo(session, owner, world["team"].id, theirs.id)
    assert elsewhere.value.code == "image_not_found"
    with pytest.raises(Forbidden):  # a viewer may not delete it
        access.photo(session, viewer, other.id, theirs.id, Action.WRITE)


# --------------------------------------------------------------------------- collages


COLLAGE_LEVELS = {  # who: level of a collage "through" made in team b from a's library
    "through": "manage",  # its creator
    "owner": None,  # the library's team, not the team it was made in
    "viewer": None,
    "s": None,
    "admin": "manage",
}


@pytest.fixture
def made_in_b(session: Session, world) -> Collage:
    return rows.job(session, world["team"], created_by="through", team_id="b")


@pytest.mark.parametrize("who", COLLAGE_LEVELS)
def test_a_collage_is_seen_by_its_creator_and_its_team_not_by_the_library_owners(
        session: Session, world, made_in_b: Collage, who: str) -> None:
    principal = world["people"][who]
    assert access.collage_level(session, principal, made_in_b) == COLLAGE_LEVELS[who]
    listed = session.scalars(sa.select(Collage.id).where(access.visible_collages(principal)))
    assert (made_in_b.id in set(listed)) == (COLLAGE_LEVELS[who] is not None)


def test_the_team_a_collage_is_made_in_manages_or_reads_it_by_role(session: Session,
                                                                   world) -> None:
    people = world["people"]
    made_in_a = rows.job(session, world["team"], created_by="s", team_id="a")
    assert access.collage(session, people["editor"], made_in_a.id, Action.WRITE) is made_in_a
    assert access.collage(session, people["viewer"], made_in_a.id) is made_in_a
    for action in (Action.WRITE, Action.DELETE):
        with pytest.raises(Forbidden):
            access.collage(session, people["viewer"], made_in_a.id, action)
    with pytest.raises(NotFound) as hidden:
        access.collage(session, people["through"], made_in_a.id)
    assert hidden.value.code == "collage_not_found"


def test_a_print_is_seen_by_whoever_sees_its_collage(session: Session, world,
                                                    made_in_b: Collage) -> None:
    render = PrintJob(collage_id=made_in_b.id, size=4000)
    session.add(render)
    session.flush()
    assert access.print_job(session, world["people"]["through"], render.id) is render
    with pytest.raises(NotFound) as hidden:
        access.print_job(session, world["people"]["owner"], render.id)
    assert hidden.value.code == "collage_not_found"
    with pytest.raises(NotFound) as missing:
        access.print_job(session, world["people"]["through"], "no-such-print")
    assert missing.value.code == "print_not_found"


# --------------------------------------------------------------------------- targets


def test_a_target_is_read_by_who_sees_a_collage_of_it_and_deleted_by_its_owner_only(
        session: Session, world) -> None:
    people = world["people"]
    target = Target(sha256="0" * 64, key="t.png", name="t.png", owner_id="through",
                    width=4, height=3)
    session.add(target)
    session.flush()
    assert access.target(session, people["through"], target.id, Action.DELETE) is target
    assert access.target(session, ADMIN, target.id, Action.DELETE) is target
    with pytest.raises(NotFound):  # no collage of it in a's team yet
        access.target(session, people["viewer"], target.id)
    rows.job(session, world["team"], created_by="through", team_id="a", target_id=target.id)
    assert access.target(session, people["viewer"], target.id) is target
    with pytest.raises(Forbidden):
        access.target(session, people["viewer"], target.id, Action.DELETE)
    with pytest.raises(NotFound) as hidden:
        access.target(session, people["stranger"], target.id)
    assert hidden.value.code == "target_not_found"
    # the list of targets is the owner's own (an administrator's: all)
    for who, seen in (("through", [target.id]), ("viewer", []), ("admin", [target.id])):
        assert list(session.scalars(sa.select(Target.id).where(
            access.visible_targets(people[who])))) == seen
