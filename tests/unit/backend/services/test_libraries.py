"""Library use-cases (services.libraries): create, list, rename, describe, delete a
library or a photo (files only it used go), queue its indexing."""

from __future__ import annotations

import dataclasses

import pytest
import sqlalchemy as sa
from sqlalchemy.orm import Session

from backend.db.models import AuditEntry, Collage, Library, Photo, PhotoState, Role
from backend.queue import INDEX_LIBRARY
from backend.services import libraries
from backend.services.errors import Forbidden, InvalidInput, NotFound
from backend.settings import Settings
from backend.storage import LocalStorage
from tests.unit.backend.services import rows
from tests.unit.backend.services.people import person


def audited(session: Session) -> list[tuple]:
    session.flush()  # the sessions do not flush by themselves
    return [(e.team_id, e.user_id, e.action, e.details)
            for e in session.scalars(sa.select(AuditEntry).order_by(AuditEntry.id))]


def test_a_library_is_personal_or_made_by_a_teams_editor(session: Session) -> None:
    editor = person(session, "e", a=Role.EDITOR)
    viewer = person(session, "v", a=Role.VIEWER)
    mine = libraries.create(session, viewer, "  Summer \n 2024 ")
    assert (mine.name, mine.owner_id, mine.team_id) == ("Summer 2024", "v", None)
    theirs = libraries.create(session, editor, "Team", team_id="a")
    assert (theirs.owner_id, theirs.team_id) == (None, "a")
    with pytest.raises(Forbidden):
        libraries.create(session, viewer, "No", team_id="a")
    with pytest.raises(NotFound):
        libraries.create(session, editor, "No", team_id="not-my-team")
    with pytest.raises(InvalidInput):
        libraries.create(session, None, "No", team_id="a")
    sample = libraries.create(session, None, "Sample")  # before the first sign-up
    assert (sample.owner_id, sample.team_id) == (None, None)
    assert audited(session) == [(None, "v", "library.created", {"name": "Summer 2024"}),
                                ("a", "e", "library.created", {"name": "Team"}),
                                (None, None, "library.created", {"name": "Sample"})]


@pytest.mark.parametrize("name", ["", "  \t ", "x" * 201])
def test_a_name_is_one_to_200_characters(session: Session, name: str) -> None:
    me = person(session, "u")
    with pytest.raises(InvalidInput) as bad:
        libraries.create(session, me, name)
    assert (bad.value.code, bad.value.details) == ("invalid_name", {"field": "name"})
    lib = libraries.create(session, me, "ok")
    with pytest.raises(InvalidInput):
        libraries.rename(session, me, lib.id, name)
    assert lib.name == "ok"


def test_the_list_holds_what_the_caller_sees_a_page_at_a_time(session: Session) -> None:
    me = person(session, "u", a=Role.VIEWER)
    person(session, "w")
    own = rows.library(session, owner="u")
    team = [rows.library(session, team="a") for _ in range(2)]
    rows.library(session, owner="w")
    assert libraries.list_libraries(session, me).total == 3
    page = libraries.list_libraries(session, me, offset=1, limit=1)
    assert (page.total, len(page.items)) == (3, 1)
    assert {lib.id for lib in libraries.list_libraries(session, me, team_id="a").items} == {
        lib.id for lib in team}
    assert own.id in {lib.id for lib in libraries.list_libraries(session, me).items}


def test_renaming_is_for_managers_and_audited(session: Session) -> None:
    owner = person(session, "o", a=Role.OWNER)
    viewer = person(session, "v", a=Role.VIEWER)
    lib = rows.library(session, team="a", name="Old")
    with pytest.raises(Forbidden):
        libraries.rename(session, viewer, lib.id, "Mine")
    assert libraries.rename(session, owner, lib.id, " New ").name == "New"
    assert audited(session) == [("a", "o", "library.renamed", {"from": "Old", "to": "New"})]


def test_what_the_caller_may_do_follows_their_level_and_a_read_only_token_may_not(
        session: Session) -> None:
    owner = person(session, "o", a=Role.OWNER)
    viewer = person(session, "v", a=Role.VIEWER)
    lib = rows.library(session, team="a")
    described = libraries.describe(session, owner, lib)
    assert described["owner"] == {"type": "team", "id": "a", "name": "A"}
    assert described["permissions"] == {"write": True, "share": True, "delete": True}
    for who in (viewer, dataclasses.replace(owner, read_only=True)):
        assert set(libraries.describe(session, who, lib)["permissions"].values()) == {False}
    mine = rows.library(session, owner="v")
    assert libraries.describe(session, viewer, mine)["owner"] == {"type": "user", "id": "v",
                                                                  "name": "v"}


def test_state_counts_name_every_state(session: Session) -> None:
    lib = rows.library(session)
    rows.photo(session, lib, 1, state=PhotoState.PENDING)
    rows.photo(session, lib, 2, state=PhotoState.PENDING)
    rows.photo(session, lib, 3)
    assert libraries.state_counts(session, lib.id) == {"pending": 2, "indexed": 1,
                                                       "rejected": 0}


def test_deleting_a_library_removes_its_rows_and_the_files_only_it_used(
        session: Session, storage: LocalStorage, settings: Settings) -> None:
    me = person(session, "u")
    doomed, kept = rows.library(session, owner="u"), rows.library(session, owner="u")
    only = storage.put_bytes(b"only mine", suffix=".jpg")
    shared = storage.put_bytes(b"in both", suffix=".jpg")
    thumb = storage.put_bytes(b"thumb", suffix=".jpg")
    rows.photo(session, doomed, 1, key=only, thumbnail_key=thumb)
    rows.photo(session, doomed, 2, key=shared)
    rows.photo(session, kept, 2, key=shared)
    rows.job(session, doomed)
    index = settings.stores_dir / doomed.id
    index.mkdir(parents=True)
    (index / "features.npy").write_bytes(b"x")
    libraries.delete(session, me, storage, settings, doomed.id)
    assert session.get(Library, doomed.id) is None
    assert session.scalar(sa.select(sa.func.count()).select_from(Collage)) == 0
    assert [p.library_id for p in session.scalars(sa.select(Photo))] == [kept.id]
    assert (storage.exists(only), storage.exists(thumb), storage.exists(shared)) == (
        False, False, True)
    assert not index.exists()


def test_deleting_a_photo_recounts_the_library_and_keeps_a_shared_file(
        session: Session, storage: LocalStorage) -> None:
    editor = person(session, "e", a=Role.EDITOR)
    viewer = person(session, "v", a=Role.VIEWER)
    lib, other = rows.library(session, team="a"), rows.library(session, team="a")
    shared = storage.put_bytes(b"in both", suffix=".jpg")
    first = rows.photo(session, lib, 1, key=shared)
    rows.photo(session, lib, 2)
    rows.photo(session, other, 1, key=shared)
    with pytest.raises(Forbidden):
        libraries.delete_photo(session, viewer, storage, lib.id, first.id)
    with pytest.raises(NotFound):  # a photo of another library
        libraries.delete_photo(session, editor, storage, other.id, first.id)
    libraries.delete_photo(session, editor, storage, lib.id, first.id)
    assert lib.photo_count == 1 and storage.exists(shared)
    assert audited(session)[-1][2:] == ("photo.deleted", {"name": "1.jpg",
                                                          "library_id": lib.id})


def test_listing_photos_filters_by_state_in_upload_order(session: Session, queue,
                                                         sent) -> None:
    me = person(session, "u")
    lib = rows.library(session, owner="u")
    made = [rows.photo(session, lib, n, state=PhotoState.PENDING if n % 2 else
                       PhotoState.INDEXED) for n in range(5)]
    pending = libraries.list_photos(session, me, lib.id, state=PhotoState.PENDING)
    assert pending.total == 2 and [p.id for p in pending.items] == [made[1].id, made[3].id]
    assert libraries.list_photos(session, me, lib.id, offset=4).items == [made[4]]
    libraries.queue_index(queue, lib.id)
    assert sent() == [("index", INDEX_LIBRARY, [lib.id])]
