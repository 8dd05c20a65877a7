"""Adding photos (services.uploads): every file of a batch answered by name, accepted,
duplicate or rejected with its reason, the good ones kept; archives member by member;
quotas counted under the space's lock; the files of refused ones removed."""

from __future__ import annotations

import io
import zipfile

import pytest
import sqlalchemy as sa
from sqlalchemy.orm import Session

from backend.db.models import AuditEntry, Library, Photo
from backend.db.session import session_factory
from backend.services import uploads
from backend.services.uploads import FileResult
from backend.settings import Settings
from backend.storage import LocalStorage
from tests.at_once import at_once
from tests.unit.backend.services import rows
from tests.unit.backend.services.people import person


def add(session: Session, storage: LocalStorage, settings: Settings, lib: Library,
        files: list[tuple[str, bytes]]) -> list[FileResult]:
    return uploads.add_uploads(session, storage, settings, lib,
                               [(name, io.BytesIO(data)) for name, data in files],
                               user_id=lib.owner_id)


def statuses(results: list[FileResult]) -> list[tuple[str, str]]:
    return [(r.name, r.status) for r in results]


def objects(storage: LocalStorage) -> int:
    if not storage.root.exists():
        return 0
    return sum(1 for p in storage.root.rglob("*") if p.is_file() and ".tmp" not in p.parts)


@pytest.fixture
def mine(session: Session) -> Library:
    person(session, "u")
    return rows.library(session, owner="u")


def test_a_corrupt_photo_is_reported_by_name_and_the_rest_are_kept(
        session: Session, storage: LocalStorage, settings: Settings, mine: Library) -> None:
    good = [rows.encoded(seed, format="JPEG") for seed in range(3)]
    truncated = rows.encoded(7, format="JPEG")[:200]
    results = add(session, storage, settings, mine, [
        ("a.jpg", good[0]), ("broken.jpg", truncated), ("b.jpg", good[1]),
        ("notes.jpg", b"just some text"), ("c.jpg", good[2])])
    assert statuses(results) == [("a.jpg", "accepted"), ("broken.jpg", "rejected"),
                                 ("b.jpg", "accepted"), ("notes.jpg", "rejected"),
                                 ("c.jpg", "accepted")]
    assert all(r.reason for r in results if r.status == "rejected")
    stored = {p.id: p.original_name for p in session.scalars(sa.select(Photo))}
    assert stored == {r.image_id: r.name for r in results if r.status == "accepted"}
    assert mine.photo_count == 3
    assert objects(storage) == 3  # the rejected files' bytes are not kept
    entry = session.scalars(sa.select(AuditEntry)).one()
    assert entry.details == {"accepted": 3, "names": ["a.jpg", "b.jpg", "c.jpg"]}


def test_the_same_photo_is_kept_once_per_library(session: Session, storage: LocalStorage,
                                                 settings: Settings, mine: Library) -> None:
    photo, other = rows.encoded(1), rows.encoded(2)
    (first,) = add(session, storage, settings, mine, [("p.png", photo)])
    again = add(session, storage, settings, mine,
                [("copy.png", photo), ("new.png", other), ("new-again.png", other)])
    assert statuses(again) == [("copy.png", "duplicate"), ("new.png", "accepted"),
                               ("new-again.png", "duplicate")]
    assert again[0].image_id == first.image_id and again[2].image_id == again[1].image_id
    elsewhere = rows.library(session, owner="u")
    assert statuses(add(session, storage, settings, elsewhere, [("p.png", photo)])) == [
        ("p.png", "accepted")]
    assert objects(storage) == 2  # content-addressed: one file per content


def test_an_archive_is_taken_member_by_member(session: Session, storage: LocalStorage,
                                              settings: Settings, mine: Library) -> None:
    packed = io.BytesIO()
    with zipfile.ZipFile(packed, "w") as archive:
        archive.writestr("trip/one.jpg", rows.encoded(1, format="JPEG"))
        archive.writestr("trip/bad.jpg", b"\xff\xd8\xff not really")
        archive.writestr("two.png", rows.encoded(2))
    results = add(session, storage, settings, mine, [("holiday.zip", packed.getvalue()),
                                                     ("loose.png", rows.encoded(3))])
    by_name = {r.name: r.status for r in results}
    assert by_name == {"holiday.zip/trip/one.jpg": "accepted",
                       "holiday.zip/trip/bad.jpg": "rejected",
                       "holiday.zip/two.png": "accepted", "loose.png": "accepted"}
    assert mine.photo_count == 3
    assert not list((settings.data_dir / "tmp").iterdir())  # the upload's copy is gone


def test_a_file_over_the_size_limit_is_refused_and_not_kept(
        session: Session, storage: LocalStorage, tmp_path, mine: Library) -> None:
    small, big = rows.encoded(1, size=(8, 8)), rows.encoded(2, size=(64, 64))
    settings = Settings(data_dir=tmp_path, sample_library=False, max_image_bytes=len(small))
    results = add(session, storage, settings, mine, [("big.png", big), ("small.png", small)])
    assert statuses(results) == [("big.png", "rejected"), ("small.png", "accepted")]
    assert results[0].reason == f"larger than the limit of {len(small):,} bytes"
    assert objects(storage) == 1


def test_a_teams_photo_quota_takes_the_first_that_fit_in_order(
        session: Session, storage: LocalStorage, settings: Settings) -> None:
    rows.teams(session, "q", max_photos=3)
    first, second = rows.library(session, team="q"), rows.library(session, team="q")
    rows.photo(session, first, 100)  # one of the team's 3 is used, in another library
    photos = [(f"{n}.png", rows.encoded(n)) for n in range(3)]
    results = add(session, storage, settings, second, [*photos, ("0-again.png", photos[2][1])])
    assert statuses(results) == [("0.png", "accepted"), ("1.png", "accepted"),
                                 ("2.png", "rejected"), ("0-again.png", "rejected")]
    assert results[2].reason == "the team's photo quota of 3 photos is used up"
    assert results[3].reason == results[2].reason  # a repeat is answered as its first copy
    assert objects(storage) == 2


def test_the_storage_quota_and_the_librarys_size_are_limits_too(
        session: Session, storage: LocalStorage, tmp_path, mine: Library) -> None:
    photos = [rows.encoded(n) for n in range(3)]
    settings = Settings(data_dir=tmp_path, sample_library=False,
                        quota_storage_bytes=len(photos[0]) + len(photos[1]) - 1)
    results = add(session, storage, settings, mine, [("0.png", photos[0]),
                                                     ("1.png", photos[1])])
    assert results[1].reason == (f"your storage quota of {settings.quota_storage_bytes:,} "
                                 "bytes would be exceeded")
    capped = Settings(data_dir=tmp_path, sample_library=False, max_images_per_library=2)
    results = add(session, storage, capped, mine, [("1.png", photos[1]),
                                                   ("2.png", photos[2])])
    assert statuses(results) == [("1.png", "accepted"), ("2.png", "rejected")]
    assert results[1].reason == "the library is full (2 photos)"


def test_uploads_at_once_to_one_space_never_pass_its_quota(
        session: Session, storage: LocalStorage, settings: Settings) -> None:
    rows.teams(session, "q", max_photos=3)
    ids = [rows.library(session, team="q").id for _ in range(3)]
    session.commit()
    sessions = session_factory(session.get_bind())

    def upload(i: int) -> int:
        with sessions() as mine:
            files = [(f"{i}-{n}.png", rows.encoded(10 * i + n)) for n in range(3)]
            results = add(mine, storage, settings, mine.get(Library, ids[i]), files)
            mine.commit()
            return sum(r.status == "accepted" for r in results)

    assert sum(at_once(3, upload)) == 3
    assert session.scalar(sa.select(sa.func.count()).select_from(Photo)) == 3


@pytest.mark.parametrize(("sent", "kept"), [
    ("C:\\Users\\me\\photo.jpg", "photo.jpg"), ("../../etc/passwd", "passwd"),
    ("a\x00b\nc.jpg", "a\ufffdb\ufffdc.jpg"), (None, "unnamed"), ("/", "unnamed"),
    ("x" * 300 + ".jpeg", "x" * 250 + ".jpeg")])
def test_a_client_file_name_keeps_its_last_printable_part(sent, kept) -> None:
    assert uploads.client_file_name(sent) == kept


def test_a_file_goes_only_once_no_row_refers_to_it(session: Session, storage: LocalStorage,
                                                   mine: Library) -> None:
    target_file = storage.put_bytes(b"target", suffix=".png")
    loose = storage.put_bytes(b"loose", suffix=".png")
    rows.job(session, mine, target_key=target_file)  # a collage keeps its target's file
    uploads.discard_unreferenced(session, storage, [target_file, loose, loose])
    assert storage.exists(target_file) and not storage.exists(loose)
