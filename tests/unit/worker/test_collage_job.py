"""A collage job that cannot run fails with a reason a person can act on (worker.collage_job),
on a real SQLite database, storage and broker."""

from __future__ import annotations

import io

import pytest
from PIL import Image

from backend.db.models import Collage, CollageState, JobEvent, Photo, PhotoState
from backend.services import collages, libraries, targets
from tests.conftest import synthetic_photo
from worker import collage_job
from worker.context import WorkerContext


def _job(context: WorkerContext, *, pending_photo: bool = False) -> str:
    """A queued collage of a library whose photos are not indexed."""
    buffer = io.BytesIO()
    Image.fromarray(synthetic_photo(64, 64, seed=1)).save(buffer, "PNG")
    buffer.seek(0)
    with context.sessions() as session:
        library = libraries.create(session, None, "L")
        if pending_photo:
            session.add(Photo(library_id=library.id, sha256="a" * 64, original_key="o",
                              original_name="a.jpg", size_bytes=1, state=PhotoState.PENDING))
        target = targets.add_target(session, context.storage, context.settings, "t.png",
                                    buffer)
        job = Collage(library_id=library.id, target_id=target.id, target_key=target.key,
                      state=CollageState.QUEUED, levels=1,
                      params=collages.validate_params({"levels": 1}, "balanced").to_dict())
        session.add(job)
        session.commit()
        return job.id


def _ended(context: WorkerContext, job_id: str) -> tuple[Collage, list[str]]:
    with context.sessions() as session:
        kinds = [row.type for row in session.query(JobEvent).filter_by(collage_id=job_id)
                 .order_by(JobEvent.id)]
        return session.get(Collage, job_id), kinds


def test_a_library_without_an_index_fails_the_job_saying_what_to_do(context) -> None:
    job_id = _job(context)
    assert collage_job.run(context, job_id) == "failed"
    job, kinds = _ended(context, job_id)
    assert job.state == CollageState.FAILED and job.stage == "failed"
    assert job.error == ("the library has no indexed photos yet: upload photos and wait for "
                         "indexing")
    assert kinds[-1] == "failed"


def test_photos_that_stay_unindexed_fail_the_job_after_the_wait(
        context, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(collage_job, "INDEX_WAIT_SECONDS", 0.0)
    job_id = _job(context, pending_photo=True)
    assert collage_job.run(context, job_id) == "failed"
    job, kinds = _ended(context, job_id)
    assert job.state == CollageState.FAILED
    assert "1 photo(s) waiting to be indexed" in job.error and "index worker" in job.error
    assert kinds[-2:] == ["stage", "failed"]  # it said it was waiting for the index first


def test_a_job_already_taken_is_nothing_to_do(context) -> None:
    job_id = _job(context)
    assert collage_job.run(context, job_id) == "failed"
    assert collage_job.run(context, job_id) == "nothing to do"  # a redelivery after the end
