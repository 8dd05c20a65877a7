"""The deep-zoom pyramid queued when a collage succeeds (prints.start_zoom)."""

from __future__ import annotations

import pytest
from sqlalchemy.orm import Session

from backend.db.models import Collage, CollageState, Library, PrintJob
from backend.services.prints import start_zoom
from backend.settings import Settings
from tests.unit.backend.services.people import person


def _collage(session: Session, state: CollageState = CollageState.SUCCEEDED) -> Collage:
    owner = person(session, f"u{session.query(Library).count()}")
    library = Library(name="L", owner_id=owner.user_id)
    session.add(library)
    session.flush()
    job = Collage(library_id=library.id, state=state, params={}, target_key="k",
                  created_by=owner.user_id)
    session.add(job)
    session.flush()
    return job


def _settings(tmp_path, **values) -> Settings:
    return Settings(data_dir=tmp_path, sample_library=False, **values)


def test_a_succeeded_collage_gets_one_pyramid_at_the_zoom_size(session, tmp_path):
    job = _collage(session)
    settings = _settings(tmp_path, zoom_size=6000)
    render = start_zoom(session, settings, job.id)
    assert render is not None
    assert (render.size, render.format, render.state, render.created_by) == (
        6000, "dzi", CollageState.QUEUED, job.created_by)
    assert start_zoom(session, settings, job.id) is None  # once
    assert session.query(PrintJob).count() == 1


@pytest.mark.parametrize(("values", "state"), [
    ({"zoom_size": 0}, CollageState.SUCCEEDED),  # pyramids are off
    ({}, CollageState.FAILED),  # nothing to show
    ({"quota_jobs": 1}, CollageState.SUCCEEDED),  # its quota space has no free slot
])
def test_no_pyramid_is_queued_when_off_unfinished_or_over_quota(session, tmp_path, values,
                                                                state):
    job = _collage(session, state)
    if "quota_jobs" in values:  # another collage of the same person is running
        session.add(Collage(library_id=job.library_id, state=CollageState.RUNNING, params={},
                            target_key="k", created_by=job.created_by))
        session.flush()
    assert start_zoom(session, _settings(tmp_path, **values), job.id) is None
    assert session.query(PrintJob).count() == 0


def test_the_pyramid_is_no_larger_than_the_largest_print(session, tmp_path):
    job = _collage(session)
    render = start_zoom(session, _settings(tmp_path, zoom_size=8000, max_print_size=4000),
                        job.id)
    assert render is not None and render.size == 4000
