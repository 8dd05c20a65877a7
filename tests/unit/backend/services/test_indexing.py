"""Photo states as indexing records them (indexing), and what ``check`` compares
(consistency)."""

from __future__ import annotations

from pathlib import Path

from PIL import Image
from sqlalchemy.orm import Session

from backend.db.models import Library, Photo, PhotoState
from backend.services import consistency, indexing
from backend.storage import LocalStorage
from tests.unit.backend.services.people import person


def _library(session: Session, *shas: str) -> tuple[str, list[Photo]]:
    owner = person(session, f"u{session.query(Library).count()}")
    library = Library(name="L", owner_id=owner.user_id)
    session.add(library)
    session.flush()
    photos = [Photo(library_id=library.id, sha256=sha, original_key=f"o{sha}",
                    original_name=f"{sha}.jpg", size_bytes=1) for sha in shas]
    session.add_all(photos)
    session.flush()
    return library.id, photos


def test_pending_photos_become_indexed_with_a_thumbnail_or_rejected_with_the_reason(
        session: Session, tmp_path: Path) -> None:
    library_id, (kept, refused, waiting) = _library(session, "a", "b", "c")
    thumbnail = tmp_path / "t.jpg"
    Image.new("RGB", (4, 3)).save(thumbnail)
    storage = LocalStorage(tmp_path / "objects")
    found = {"a": indexing.Indexed(height=30, width=40, thumbnail=thumbnail)}
    indexing.record(session, storage, library_id, {refused.id: "not an image"}, found.get)
    assert (kept.state, kept.width, kept.height) == (PhotoState.INDEXED, 40, 30)
    assert storage.read_bytes(kept.thumbnail_key) == thumbnail.read_bytes()
    assert (refused.state, refused.reason) == (PhotoState.REJECTED, "not an image")
    assert waiting.state == PhotoState.PENDING and waiting.thumbnail_key is None
    session.flush()
    rows = indexing.photos_of(session, library_id)
    assert sorted((pid, state) for pid, _key, state in rows) == sorted(
        [(kept.id, PhotoState.INDEXED), (refused.id, PhotoState.REJECTED),
         (waiting.id, PhotoState.PENDING)])
    assert consistency.indexed_libraries(session) == [library_id]
    indexing.mark_pending(session, library_id)  # the index is rebuilt
    session.expire_all()
    assert {p.state for p in session.query(Photo)} == {PhotoState.PENDING}
    assert {p.reason for p in session.query(Photo)} == {None}


def test_a_library_that_is_gone_has_no_photos_to_index(session: Session) -> None:
    assert indexing.photos_of(session, "no-such-library") is None


def test_check_compares_the_keys_rows_refer_to(session: Session) -> None:
    library_id, (photo,) = _library(session, "a")
    photo.thumbnail_key = "thumb"
    session.flush()
    assert {"oa", "thumb"} <= consistency.referenced_keys(session)
    assert consistency.originals(session) == [(photo.id, "a.jpg", "oa")]
    assert indexing.library_ids(session) == [library_id]
