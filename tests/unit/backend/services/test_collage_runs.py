"""What an attempt at a collage writes (collage_runs): only while it owns the job."""

from __future__ import annotations

from datetime import timedelta

import pytest
from sqlalchemy.orm import Session

from backend import events
from backend.db.models import Collage, CollagePass, CollageState, JobEvent, Library, Photo
from backend.services import collage_runs, job_lease
from tests.unit.backend.services.people import person

FILES = {"image_key": "i", "error_map_key": "e", "active_key": None}


@pytest.fixture
def running(session: Session) -> Collage:
    """A collage its first attempt runs."""
    owner = person(session, "u")
    library = Library(name="L", owner_id=owner.user_id)
    session.add(library)
    session.flush()
    job = Collage(library_id=library.id, state=CollageState.QUEUED, params={}, target_key="k",
                  created_by=owner.user_id, seed=5, preset="balanced", levels=2)
    session.add(job)
    session.flush()
    claimed = job_lease.claim(session, job.id, lease=timedelta(seconds=60), worker="w")
    assert claimed is not None and claimed.attempts == 1
    return claimed


def _published(session: Session, job: Collage) -> list[tuple[str, dict]]:
    session.flush()  # the sessions do not flush by themselves
    rows = session.query(JobEvent).filter_by(collage_id=job.id).order_by(JobEvent.id)
    return [(row.type, row.payload) for row in rows if row.type != "state"]


def _pass(level: int) -> tuple[events.PassRecord, events.PassEvent]:
    record = events.PassRecord(level=level, tiles=10, refined=4, next_active=2,
                               metrics={"psnr_y": {"0.02": 20.0}})
    return record, events.PassEvent(**record.model_dump(), levels=2, percent=50.0)


def test_a_report_writes_progress_and_its_event_only_while_the_attempt_owns_the_job(
        session: Session, running: Collage) -> None:
    event = events.StageEvent(stage="matching", level=0, percent=10.0)
    assert collage_runs.report(session, running.id, 1, event, stage="matching", progress=0.1)
    session.refresh(running)
    assert (running.stage, running.progress) == ("matching", 0.1)
    assert not collage_runs.report(session, running.id, 2, event, stage="tiling")  # not its own
    running.cancel_requested = True
    session.flush()
    assert not collage_runs.report(session, running.id, 1, None, progress=0.2)
    assert [t for t, _ in _published(session, running)] == ["stage"]


def test_a_pass_is_stored_in_the_shape_it_is_shown_and_published_once(
        session: Session, running: Collage) -> None:
    record, event = _pass(0)
    assert collage_runs.record_pass(session, running.id, 1, record, FILES, event, progress=0.5)
    session.commit()  # as the worker does
    row = session.query(CollagePass).filter_by(collage_id=running.id).one()
    assert events.PassRecord.model_validate(row.metrics) == record
    # a redelivered attempt makes the same pass: its files replace the row, no new event
    again = job_lease.claim(session, running.id, lease=timedelta(0), worker="w2")
    assert again is not None and again.attempts == 2
    files = {**FILES, "image_key": "i2"}
    assert collage_runs.record_pass(session, running.id, 2, record, files, event, progress=0.5)
    session.commit()
    assert session.query(CollagePass).filter_by(collage_id=running.id).one().image_key == "i2"
    published = _published(session, running)
    assert [t for t, _ in published] == ["pass"]
    assert published[0][1]["metrics"] == record.metrics and published[0][1]["tiles"] == 10


def test_the_plan_names_each_tiles_photo_by_the_librarys_rows(session: Session,
                                                               running: Collage) -> None:
    session.add(Photo(library_id=running.library_id, sha256="a" * 64, original_key="o",
                      original_name="beach.jpg", size_bytes=1))
    session.flush()
    photo_id = session.query(Photo).one().id
    tiles = [{"photo": {"sha256": "a" * 64, "name": "x"}}, {"photo": {"sha256": "b" * 64,
                                                                      "name": "gone.jpg"}}]
    plan = collage_runs.plan_of(session, running.id, {"tiles": tiles, "metrics": {}},
                                passes=[])
    assert [t["photo"] for t in plan["tiles"]] == [
        {"sha256": "a" * 64, "name": "beach.jpg", "id": photo_id},
        {"sha256": "b" * 64, "name": "gone.jpg", "id": None}]
    assert (plan["seed"], plan["collage_id"], plan["passes"]) == (5, running.id, [])
    assert "thumbnail" not in plan["tiles"][0]["photo"]  # URLs are the API's


def test_an_attempt_ends_its_job_once(session: Session, running: Collage) -> None:
    assert collage_runs.succeed(session, running.id, 1, {"accuracy": 1.0}, result_key="r")
    session.refresh(running)
    assert (running.state, running.result_key, running.progress) == (
        CollageState.SUCCEEDED, "r", 1.0)
    assert not collage_runs.succeed(session, running.id, 1, {}, result_key="r2")
    collage_runs.fail(session, running.id, 1, "too late")  # not running any more
    collage_runs.cancelled(session, running.id, 1)
    assert [t for t, _ in _published(session, running)] == ["done"]


@pytest.mark.parametrize(("end", "state", "event"), [
    (lambda s, j: collage_runs.fail(s, j, 1, "the target is not an image"),
     CollageState.FAILED, ("failed", {"reason": "the target is not an image"})),
    (lambda s, j: collage_runs.cancelled(s, j, 1), CollageState.CANCELLED, ("cancelled", {})),
])
def test_a_failed_or_cancelled_attempt_says_so(session: Session, running: Collage, end, state,
                                               event) -> None:
    end(session, running.id)
    session.refresh(running)
    assert running.state == state and running.heartbeat_at is None
    assert _published(session, running) == [event]
