"""Every pass of a finished collage in one zip (services.pass_downloads): the stored
PNGs as they are, in order, streamed; only for a succeeded collage whose files are all
stored."""

from __future__ import annotations

import io
import zipfile

import pytest
from sqlalchemy.orm import Session

from backend.db.models import Collage, CollagePass, CollageState
from backend.services import pass_downloads
from backend.services.errors import Conflict, NotFound
from backend.storage import LocalStorage
from tests.unit.backend.services import rows


def finished(session: Session, storage: LocalStorage) -> Collage:
    """A succeeded collage of two passes (given out of order) and its result, stored."""
    job = rows.job(session, rows.library(session), state=CollageState.SUCCEEDED,
                   result_key=storage.put_bytes(b"result" * 5000, suffix=".png"))
    for level in (1, 0):
        error = storage.put_bytes(f"error {level}".encode(), suffix=".png")
        session.add(CollagePass(collage_id=job.id, level=level,
                                image_key=storage.put_bytes(f"pass {level}".encode(),
                                                            suffix=".png"),
                                error_map_key=error))
    session.flush()
    session.refresh(job)
    return job


def test_the_zip_holds_each_pass_then_its_error_map_then_the_result_as_stored(
        session: Session, storage: LocalStorage, monkeypatch) -> None:
    job = finished(session, storage)
    files = pass_downloads.members(job)
    assert [name for name, _ in files] == ["pass-1.png", "pass-1-error-map.png", "pass-2.png",
                                           "pass-2-error-map.png", "result.png"]
    monkeypatch.setattr(pass_downloads, "CHUNK", 1000)  # the result comes in pieces
    pieces = list(pass_downloads.stream(storage, files))
    assert len(pieces) > 5
    with zipfile.ZipFile(io.BytesIO(b"".join(pieces))) as archive:
        assert archive.testzip() is None
        assert [i.compress_type for i in archive.infolist()] == [zipfile.ZIP_STORED] * 5
        for name, key in files:
            with storage.open(key) as stored:
                assert archive.read(name) == stored.read(), name


@pytest.mark.parametrize("state", [CollageState.QUEUED, CollageState.RUNNING,
                                   CollageState.FAILED])
def test_only_a_succeeded_collage_has_one(session: Session, storage: LocalStorage,
                                          state: CollageState) -> None:
    job = finished(session, storage)
    job.state = state
    with pytest.raises(Conflict) as early:
        pass_downloads.members(job)
    assert (early.value.code, early.value.details) == ("not_ready", {"state": state.value})


def test_a_file_no_longer_stored_is_named_before_a_byte_is_sent(
        session: Session, storage: LocalStorage) -> None:
    job = finished(session, storage)
    files = pass_downloads.members(job)
    storage.delete(files[2][1])
    with pytest.raises(NotFound, match="pass-2.png of this collage is no longer stored"):
        pass_downloads.check_stored(storage, files)
