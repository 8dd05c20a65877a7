"""Targets (services.targets): stored once per owner and bytes, checked before a row
exists, listed by owner, deleted keeping the collages made from them whole."""

from __future__ import annotations

import io

import pytest
import sqlalchemy as sa
from sqlalchemy.orm import Session

from backend.db.models import AuditEntry, Collage, Role, Target
from backend.services import targets
from backend.services.errors import Forbidden, InvalidInput
from backend.settings import Settings
from backend.storage import LocalStorage
from tests.unit.backend.services import rows
from tests.unit.backend.services.people import person


def stored(storage: LocalStorage) -> list:
    """The objects in storage (the temporary folder left out)."""
    if not storage.root.exists():
        return []
    return [p for p in storage.root.rglob("*") if p.is_file() and ".tmp" not in p.parts]


def upload(session: Session, storage: LocalStorage, settings: Settings, data: bytes, *,
           owner: str | None = "u", name: str = "t.png") -> tuple[Target, bool]:
    return targets.store_target(session, storage, settings, name, io.BytesIO(data),
                                owner_id=owner)


def test_the_same_bytes_give_the_owners_earlier_target_and_another_owner_their_own(
        session: Session, storage: LocalStorage, settings: Settings) -> None:
    person(session, "u")
    person(session, "w")
    data = rows.encoded(1, size=(30, 40))
    first, new = upload(session, storage, settings, data)
    assert new and (first.width, first.height, first.name, first.owner_id) == (40, 30,
                                                                               "t.png", "u")
    again, new_again = upload(session, storage, settings, data, name="renamed.png")
    assert (again.id, again.name, new_again) == (first.id, "t.png", False)
    theirs, theirs_new = upload(session, storage, settings, data, owner="w")
    nobodys, _ = upload(session, storage, settings, data, owner=None)
    assert theirs_new and len({first.id, theirs.id, nobodys.id}) == 3
    assert theirs.key == first.key and len(stored(storage)) == 1  # one file for all


def test_a_bad_target_is_refused_by_name_and_leaves_no_row_and_no_file(
        session: Session, storage: LocalStorage, tmp_path) -> None:
    settings = Settings(data_dir=tmp_path, sample_library=False, max_target_pixels=1000,
                        max_image_bytes=5000)
    cases = [(b"not an image at all", "not_an_image"),
             (rows.encoded(2, size=(40, 40), format="JPEG"), "too_many_pixels"),
             (rows.encoded(3, size=(64, 64)), "target_too_large")]
    for data, code in cases:
        with pytest.raises(InvalidInput) as bad:
            upload(session, storage, settings, data, name="bad.png")
        assert (bad.value.code, bad.value.details) == (code, {"field": "target"})
        if code != "target_too_large":
            assert bad.value.message.startswith("target 'bad.png': ")
    assert session.scalar(sa.select(sa.func.count()).select_from(Target)) == 0
    assert stored(storage) == []


def test_deleting_a_target_keeps_its_file_while_a_collage_shows_it(
        session: Session, storage: LocalStorage, settings: Settings) -> None:
    owner = person(session, "u", a=Role.OWNER)
    target, _ = upload(session, storage, settings, rows.encoded(4))
    lib = rows.library(session, team="a")
    made = [rows.job(session, lib, target_id=target.id, target_key=target.key,
                     created_by="u", team_id="a") for _ in range(2)]
    assert targets.delete_target(session, owner, storage, target.id) == 2
    assert session.get(Target, target.id) is None
    session.expire_all()
    assert [(j.target_id, j.target_key) for j in made] == [(None, target.key)] * 2
    assert storage.exists(target.key)  # the collages still show it
    entry = session.scalars(sa.select(AuditEntry)).one()
    assert (entry.action, entry.subject_id, entry.details) == (
        "target.deleted", target.id, {"name": "t.png", "collages": 2})
    # a target no collage was made from: its file goes with it
    alone, _ = upload(session, storage, settings, rows.encoded(5))
    assert targets.delete_target(session, owner, storage, alone.id) == 0
    assert not storage.exists(alone.key)
    assert session.scalar(sa.select(sa.func.count()).select_from(Collage)) == 2


def test_only_the_owner_deletes_a_target_the_team_sees(
        session: Session, storage: LocalStorage, settings: Settings) -> None:
    person(session, "u", a=Role.EDITOR)
    editor = person(session, "e", a=Role.EDITOR)
    target, _ = upload(session, storage, settings, rows.encoded(6))
    rows.job(session, rows.library(session, team="a"), target_id=target.id, created_by="u",
             team_id="a")
    with pytest.raises(Forbidden):
        targets.delete_target(session, editor, storage, target.id)
    assert session.get(Target, target.id) is not None and storage.exists(target.key)


def test_the_list_is_the_owners_newest_first_a_page_at_a_time(
        session: Session, storage: LocalStorage, settings: Settings) -> None:
    me = person(session, "u")
    person(session, "w")
    mine = [upload(session, storage, settings, rows.encoded(seed))[0] for seed in range(3)]
    upload(session, storage, settings, rows.encoded(9), owner="w")
    page, total = targets.list_targets(session, me, offset=1, limit=1)
    assert total == 3 and [t.id for t in page] == [mine[1].id]
    every, _ = targets.list_targets(session, me)
    assert [t.id for t in every] == [t.id for t in reversed(mine)]
