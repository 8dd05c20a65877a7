"""Engine events -> job rows, stored PNGs and published events (worker.reporting), on a
real SQLite database and storage: only while the attempt owns the job."""

from __future__ import annotations

from datetime import timedelta

import numpy as np
import pytest

from backend.db.models import Collage, CollagePass, CollageState, JobEvent, Library
from backend.services import collages, job_lease
from worker.context import WorkerContext
from worker.engine.events import PassDone, StageStarted
from worker.reporting import Heartbeat, JobCancelled, JobLost, Reporter, percent

LEASE = timedelta(minutes=1)


@pytest.fixture
def reporter(context: WorkerContext) -> Reporter:
    """The reporter of the first attempt at a two-pass collage (its heartbeat not started)."""
    with context.sessions() as session:
        library = Library(name="L")
        session.add(library)
        session.flush()
        job = Collage(library_id=library.id, state=CollageState.QUEUED, target_key="k",
                      params=collages.validate_params({"levels": 2}, "balanced").to_dict(),
                      levels=2)
        session.add(job)
        session.commit()
        job = job_lease.claim(session, job.id, lease=LEASE, worker="w")
        session.commit()
    return Reporter(context, job, job.attempts, Heartbeat(context, job.id, job.attempts, 1.0))


def _events(context: WorkerContext, job_id: str) -> list[tuple[str, dict]]:
    with context.sessions() as session:
        rows = session.query(JobEvent).filter_by(collage_id=job_id).order_by(JobEvent.id)
        return [(row.type, row.payload) for row in rows if row.type != "state"]


def _pass(level: int) -> PassDone:
    image = np.full((8, 8, 3), 0.5, np.float32)
    overlay = image if level == 0 else None
    return PassDone(level, image, np.zeros((8, 8), np.float32), overlay, 10, 10 if level == 0
                    else 3, 3 if level == 0 else 0, {"psnr_y": {"0.02": 20.0 + level}})


def test_a_stage_and_a_pass_reach_the_job_its_rows_and_its_stream(context, reporter) -> None:
    reporter.handle(StageStarted("matching", 0))
    reporter.handle(_pass(0))
    with context.sessions() as session:
        job = session.get(Collage, reporter.job_id)
        assert (job.stage, job.level) == ("matching", 0)
        assert job.progress == pytest.approx(percent("tiling", 1, 0.0, 2) / 100)
        row = session.query(CollagePass).one()
        assert row.metrics == {"level": 0, "tiles": 10, "refined": 10, "next_active": 3,
                               "metrics": {"psnr_y": {"0.02": 20.0}}}
        assert row.active_key is not None and context.storage.path(row.image_key).exists()
    (stage_type, stage), (pass_type, published) = _events(context, reporter.job_id)
    assert (stage_type, stage["stage"], stage["level"]) == ("stage", "matching", 0)
    assert pass_type == "pass"
    assert {k: published[k] for k in ("level", "levels", "tiles", "refined", "next_active",
                                      "metrics")} == {**row.metrics, "levels": 2}
    assert published["urls"] == {}  # the API adds them (backend.api.urls)
    assert reporter.passes == [row.metrics]  # the plan lists the same record


def test_an_attempt_that_lost_its_job_writes_nothing(context, reporter) -> None:
    with context.sessions() as session:  # presumed dead: another attempt takes over
        taken = job_lease.claim(session, reporter.job_id, lease=timedelta(0), worker="w2")
        session.commit()
    assert taken is not None and taken.attempts == reporter.attempt + 1
    with pytest.raises(JobLost):
        reporter.handle(_pass(0))
    with pytest.raises(JobLost):  # the heartbeat noticed: no more writes are tried
        reporter.handle(StageStarted("tiling", 1))
    with context.sessions() as session:
        assert session.query(CollagePass).count() == 0
    assert _events(context, reporter.job_id) == []


def test_a_cancel_request_stops_the_attempt_at_its_next_event(context, reporter) -> None:
    with context.sessions() as session:
        session.get(Collage, reporter.job_id).cancel_requested = True
        session.commit()
    with pytest.raises(JobCancelled):
        reporter.handle(StageStarted("matching", 0))
    assert _events(context, reporter.job_id) == []
