"""The concurrent-jobs quota (services.job_slots): counted per quota space and for the
install, collages and print renders alike, and held under concurrency."""

from __future__ import annotations

import pytest
from sqlalchemy.orm import Session

from backend.db.models import Collage, CollageState, Library, PrintJob
from backend.db.session import session_factory
from backend.services import job_slots
from backend.services.errors import TooManyJobs
from backend.settings import Settings
from tests.at_once import at_once
from tests.unit.backend.services.people import person
from tests.unit.backend.services.rows import TARGET_KEY, job, library, teams


def test_a_teams_slots_count_its_queued_and_running_collages_and_prints(
        session: Session, settings: Settings) -> None:
    teams(session, "a", max_concurrent_jobs=3)
    teams(session, "b")
    one, two = library(session, team="a"), library(session, team="a")
    job(session, one)  # queued
    done = job(session, two, state=CollageState.SUCCEEDED)
    job(session, two, state=CollageState.FAILED)
    session.add(PrintJob(collage_id=done.id, size=4000, state=CollageState.RUNNING))
    for _ in range(3):
        job(session, library(session, team="b"))  # another space's jobs
    job_slots.reserve(session, settings, one)  # 2 of 3 used: one is free
    job(session, one, state=CollageState.RUNNING)
    with pytest.raises(TooManyJobs) as full:
        job_slots.reserve(session, settings, two)
    assert (full.value.code, full.value.details) == ("quota_exceeded", {"limit": 3})
    assert str(full.value).startswith("the team's quota of 3 concurrent jobs")


def test_a_persons_own_libraries_share_the_default_quota_their_teams_do_not_count(
        session: Session, tmp_path) -> None:
    settings = Settings(data_dir=tmp_path, sample_library=False, quota_jobs=2)
    person(session, "p")
    teams(session, "a")
    mine, also_mine = library(session, owner="p"), library(session, owner="p")
    for _ in range(2):
        job(session, library(session, team="a"))
    job(session, mine)
    job_slots.reserve(session, settings, also_mine)
    job(session, also_mine)
    with pytest.raises(TooManyJobs) as full:
        job_slots.reserve(session, settings, mine)
    assert full.value.details == {"limit": 2} and str(full.value).startswith("your quota")


def test_the_install_wide_cap_holds_whatever_the_space(session: Session, tmp_path) -> None:
    settings = Settings(data_dir=tmp_path, sample_library=False, max_concurrent_jobs=2)
    teams(session, "a", "b", "c")
    a, b, c = (library(session, team=name) for name in "abc")
    job(session, a)
    session.add(PrintJob(collage_id=job(session, b, state=CollageState.SUCCEEDED).id,
                         size=4000))  # a queued print takes an install slot too
    session.flush()
    with pytest.raises(TooManyJobs) as full:
        job_slots.reserve(session, settings, c)
    assert (full.value.code, full.value.details) == ("too_many_jobs", {"limit": 2})


def test_the_reservation_holds_the_write_lock_until_commit(session: Session,
                                                          settings: Settings,
                                                          writer_waits) -> None:
    lib = library(session, team=None)
    session.commit()
    assert not writer_waits()
    job_slots.reserve(session, settings, lib)
    assert writer_waits()
    session.commit()
    assert not writer_waits()


def test_requests_at_once_get_exactly_the_quota(session: Session, tmp_path) -> None:
    settings = Settings(data_dir=tmp_path, sample_library=False, quota_jobs=2)
    teams(session, "a")
    lib_id = library(session, team="a").id
    session.commit()
    sessions = session_factory(session.get_bind())

    def ask(_: int) -> str:
        with sessions() as mine:
            try:
                job_slots.reserve(mine, settings, mine.get(Library, lib_id))
            except TooManyJobs:
                return "refused"
            mine.add(Collage(library_id=lib_id, params={}, target_key=TARGET_KEY))
            mine.commit()
            return "queued"

    assert sorted(at_once(6, ask)) == ["queued"] * 2 + ["refused"] * 4
    assert session.query(Collage).count() == 2
