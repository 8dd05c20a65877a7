"""Indexing a library and the data-safety commands (worker.indexing, worker.maintenance)
on a real SQLite database, storage and engine store."""

from __future__ import annotations

import io

import pytest
from PIL import Image

from backend.db.models import Photo, PhotoState
from backend.services import libraries, uploads
from tests.conftest import synthetic_photo
from worker.context import WorkerContext
from worker.indexing import index_library
from worker.maintenance import check, reindex


def _jpeg(seed: int) -> bytes:
    buffer = io.BytesIO()
    Image.fromarray(synthetic_photo(96, 128, seed=seed)).save(buffer, "JPEG", quality=90)
    return buffer.getvalue()


@pytest.fixture
def library_id(context: WorkerContext) -> str:
    """A library of three photos waiting to be indexed."""
    with context.sessions() as session:
        library = libraries.create(session, None, "Holidays")
        files = [(f"p{i}.jpg", io.BytesIO(_jpeg(i))) for i in range(3)]
        uploads.add_uploads(session, context.storage, context.settings, library, files)
        session.commit()
        return library.id


def _photos(context: WorkerContext) -> list[Photo]:
    with context.sessions() as session:
        return list(session.query(Photo).order_by(Photo.original_name))


def test_indexing_gives_each_photo_its_size_and_thumbnail(context, library_id) -> None:
    assert {p.state for p in _photos(context)} == {PhotoState.PENDING}
    totals = index_library(context, library_id)
    assert (totals["indexed"], totals["rejected"]) == (3, 0)
    for photo in _photos(context):
        assert (photo.state, photo.width, photo.height) == (PhotoState.INDEXED, 128, 96)
        with Image.open(context.storage.path(photo.thumbnail_key)) as thumbnail:
            assert thumbnail.format == "JPEG"
    assert check(context).ok


def test_a_photo_whose_original_is_gone_is_rejected_saying_so(context, library_id) -> None:
    lost = _photos(context)[0]
    context.storage.path(lost.original_key).unlink()
    totals = index_library(context, library_id)
    assert (totals["indexed"], totals["rejected"]) == (2, 1)
    rejected = next(p for p in _photos(context) if p.id == lost.id)
    assert rejected.state == PhotoState.REJECTED and "missing from storage" in rejected.reason
    report = check(context)
    assert [pid for pid, _name, _key in report.missing_originals] == [lost.id]


def test_reindex_rebuilds_a_lost_index_from_the_originals(context, library_id) -> None:
    index_library(context, library_id)
    manifest = context.settings.stores_dir / library_id / "manifest.json"
    manifest.unlink()
    assert check(context).missing_indexes == [library_id]
    assert reindex(context)[library_id]["indexed"] == 3
    assert manifest.exists() and check(context).ok
    assert {p.state for p in _photos(context)} == {PhotoState.INDEXED}


def test_indexing_a_deleted_library_does_nothing(context) -> None:
    assert index_library(context, "no-such-library") == {"rounds": 0, "indexed": 0,
                                                         "rejected": 0}
