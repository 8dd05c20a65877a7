"""The job lease (services.job_lease): claim, heartbeat, progress, finish, fair order and
reconciliation, on a migrated SQLite and a SQLite broker. A print render is held with
the same lease."""

from __future__ import annotations

from datetime import timedelta

import pytest
import sqlalchemy as sa
from sqlalchemy.orm import Session

from backend.db.models import Collage, CollageState, JobEvent, PhotoState, PrintJob
from backend.db.session import session_factory
from backend.queue import INDEX_LIBRARY, RENDER_PRINT, RUN_COLLAGE
from backend.services import job_lease
from tests.unit.backend.services.people import person
from tests.unit.backend.services.rows import job, library, photo, teams

HOUR_AGO = job_lease.now() - timedelta(hours=1)
LONG_AGO = job_lease.now() - timedelta(minutes=10)


def libraries(session: Session, *names: str) -> list:
    """A library of each team ``names``."""
    return [library(session, team=row.id) for row in teams(session, *names)]


def queued(session: Session, lib, n: int = 1, *, start: int = 0) -> list[Collage]:
    """``n`` queued jobs of ``lib``, created a second apart from ``start`` s past an hour ago."""
    return [job(session, lib, created_at=HOUR_AGO + timedelta(seconds=start + i))
            for i in range(n)]


def running(session: Session, lib, *, beat=None, attempts: int = 1, **values) -> Collage:
    return job(session, lib, state=CollageState.RUNNING, attempts=attempts,
               heartbeat_at=beat or job_lease.now(), started_at=values.pop("started", LONG_AGO),
               created_at=HOUR_AGO - timedelta(hours=1), **values)


def state_events(session: Session, job_id: str) -> list[dict]:
    return [e.payload for e in session.scalars(
        sa.select(JobEvent).where(JobEvent.collage_id == job_id, JobEvent.type == "state")
        .order_by(JobEvent.id))]


# --------------------------------------------------------------------------- fair order


def test_fair_order_puts_busy_spaces_last_and_recently_served_ones_after_the_others(
        session: Session) -> None:
    a, b, c = libraries(session, "A", "B", "C")
    running(session, a)  # A has a job running
    job(session, b, state=CollageState.SUCCEEDED, started_at=LONG_AGO,
        finished_at=LONG_AGO)  # B was served ten minutes ago, C never
    a_jobs = queued(session, a, 2, start=0)  # A's were queued first
    b_jobs = queued(session, b, 2, start=2)
    c_jobs = queued(session, c, 1, start=4)
    order = [j.id for j in job_lease.fair_order(session)]
    # C (never served), then B (served), then A (one running); oldest first in a space
    assert order == [j.id for j in [*c_jobs, *b_jobs, *a_jobs]]


def test_fair_order_counts_a_persons_own_libraries_as_one_space_and_skips_cancelled_ones(
        session: Session) -> None:
    person(session, "p")
    person(session, "q")
    own, other = library(session, owner="p"), library(session, owner="p", name="L2")
    theirs = library(session, owner="q")
    running(session, own)  # p's space is busy in one library: both of p's wait
    mine = queued(session, other, 1, start=0) + queued(session, own, 1, start=1)
    cancelled = queued(session, theirs, 1, start=2)[0]
    cancelled.cancel_requested = True
    waiting = queued(session, theirs, 1, start=3)
    session.flush()
    assert [j.id for j in job_lease.fair_order(session)] == [j.id for j in [*waiting, *mine]]


# --------------------------------------------------------------------------- claim


def test_a_claim_takes_the_job_runs_it_as_attempt_one_and_says_so(session: Session) -> None:
    (lib,) = libraries(session, "A")
    (queued_job,) = queued(session, lib)
    session.commit()
    taken = job_lease.claim(session, queued_job.id, worker="host:1")
    assert (taken.id, taken.state, taken.attempts, taken.worker, taken.stage) == (
        queued_job.id, CollageState.RUNNING, 1, "host:1", "starting")
    assert taken.started_at is not None and taken.heartbeat_at is not None
    assert state_events(session, taken.id) == [{"state": "running", "attempt": 1}]
    # a second delivery of the same message while the first runs it: retry later
    with pytest.raises(job_lease.Busy):
        job_lease.claim(session, queued_job.id, worker="host:2")
    assert job_lease.claim(session, "no-such-job", worker="host:2") is None


def test_a_dead_workers_job_is_taken_over_keeping_its_start_and_clearing_its_error(
        session: Session) -> None:
    (lib,) = libraries(session, "A")
    dead = running(session, lib, beat=LONG_AGO, attempts=3, error="half-written")
    other = queued(session, lib)[0]
    session.commit()
    taken = job_lease.claim(session, other.id, lease=timedelta(seconds=20), worker="w2")
    assert (taken.id, taken.attempts, taken.worker, taken.error) == (dead.id, 4, "w2", None)
    assert taken.started_at == LONG_AGO  # a takeover is no new start (fair order reads it)
    assert state_events(session, dead.id) == [{"state": "running", "attempt": 4}]
    assert session.get(Collage, other.id).state == CollageState.QUEUED


def test_a_long_lease_keeps_a_quiet_worker_its_job(session: Session) -> None:
    (lib,) = libraries(session, "A")
    quiet = running(session, lib, beat=LONG_AGO)
    session.commit()
    with pytest.raises(job_lease.Busy):
        job_lease.claim(session, quiet.id, lease=timedelta(hours=1), worker="w2")
    assert session.get(Collage, quiet.id, populate_existing=True).attempts == 1


def test_a_delivery_that_read_the_job_before_another_took_it_does_not_take_it_too(
        session: Session) -> None:
    (lib,) = libraries(session, "A")
    (queued_job,) = queued(session, lib)
    session.commit()
    with session_factory(session.get_bind())() as other:
        seen = other.get(Collage, queued_job.id)  # read at attempts 0
        assert job_lease.claim(session, queued_job.id, worker="first") is not None
        assert not job_lease._take(other, seen, "second")  # its compare-and-set fails
    row = session.get(Collage, queued_job.id, populate_existing=True)
    assert (row.attempts, row.worker) == (1, "first")


def test_a_delivery_never_takes_a_job_a_live_worker_holds_even_seen_afresh(
        session: Session) -> None:
    """What a claim does with its later candidates once an earlier one was lost to
    another delivery: it reads them again (the rollback expired them), and one may
    have just been taken too."""
    (lib,) = libraries(session, "A")
    (queued_job,) = queued(session, lib)
    session.commit()
    assert job_lease.claim(session, queued_job.id, worker="first") is not None
    with session_factory(session.get_bind())() as other:
        held = other.get(Collage, queued_job.id)  # running, attempt 1, fresh heartbeat
        assert not job_lease._take(other, held, "second")
    row = session.get(Collage, queued_job.id, populate_existing=True)
    assert (row.attempts, row.worker) == (1, "first")


def test_a_cancelled_job_whose_worker_died_is_ended_and_the_delivery_runs_the_next(
        session: Session) -> None:
    (lib,) = libraries(session, "A")
    dead = running(session, lib, beat=LONG_AGO, cancel_requested=True)
    (next_job,) = queued(session, lib)
    session.commit()
    taken = job_lease.claim(session, dead.id, worker="w")
    assert taken.id == next_job.id
    ended = session.get(Collage, dead.id)
    assert (ended.state, ended.heartbeat_at) == (CollageState.CANCELLED, None)
    assert ended.finished_at is not None
    assert [e.type for e in session.scalars(sa.select(JobEvent).where(
        JobEvent.collage_id == dead.id))] == ["cancelled"]


# --------------------------------------------------------------------------- while running


def test_a_heartbeat_renews_the_lease_of_its_own_attempt_only(session: Session) -> None:
    (lib,) = libraries(session, "A")
    held = running(session, lib, beat=LONG_AGO, attempts=2)
    session.commit()
    assert not job_lease.heartbeat(session, held.id, 1)  # an earlier attempt
    assert session.get(Collage, held.id, populate_existing=True).heartbeat_at == LONG_AGO
    assert job_lease.heartbeat(session, held.id, 2)
    assert session.get(Collage, held.id, populate_existing=True).heartbeat_at > LONG_AGO
    assert job_lease.collage_heartbeat(session, held.id, 2) == "held"
    assert job_lease.collage_heartbeat(session, held.id, 1) == "lost"
    assert job_lease.collage_heartbeat(session, "gone", 2) == "lost"
    session.get(Collage, held.id).cancel_requested = True
    session.commit()
    assert not job_lease.heartbeat(session, held.id, 2)  # it owns it, but must stop
    assert job_lease.collage_heartbeat(session, held.id, 2) == "cancelled"
    assert job_lease.collage_heartbeat(session, held.id, 1) == "lost"


def test_progress_is_written_by_the_owning_attempt_until_a_cancel(session: Session) -> None:
    (lib,) = libraries(session, "A")
    held = running(session, lib, attempts=2)
    session.commit()
    assert job_lease.update_progress(session, held.id, 2, stage="matching", progress=0.25)
    assert not job_lease.update_progress(session, held.id, 1, progress=0.9)
    session.commit()
    row = session.get(Collage, held.id, populate_existing=True)
    assert (row.stage, row.progress) == ("matching", 0.25)
    row.cancel_requested = True
    session.commit()
    assert not job_lease.update_progress(session, held.id, 2, progress=0.5)
    assert session.get(Collage, held.id, populate_existing=True).progress == 0.25


def test_only_the_owning_attempt_finishes_the_job_and_only_once(session: Session) -> None:
    (lib,) = libraries(session, "A")
    held = running(session, lib, attempts=2)
    session.commit()
    assert not job_lease.finish(session, held.id, 1, CollageState.FAILED, error="late")
    assert job_lease.finish(session, held.id, 2, CollageState.SUCCEEDED, result_key="r.png")
    session.commit()
    # the first attempt, finishing late, changes nothing; neither does a second finish
    assert not job_lease.finish(session, held.id, 2, CollageState.FAILED, error="again")
    row = session.get(Collage, held.id, populate_existing=True)
    assert (row.state, row.result_key, row.error, row.heartbeat_at) == (
        CollageState.SUCCEEDED, "r.png", None, None)
    assert row.finished_at is not None
    assert job_lease.claim(session, held.id, worker="late") is None


def test_metrics_added_later_point_at_the_new_plan_and_free_the_old_unless_shared(
        session: Session) -> None:
    (lib,) = libraries(session, "A")
    done = job(session, lib, state=CollageState.SUCCEEDED, attempts=2, plan_key="old",
               metrics={"psnr": 30.0})
    assert job_lease.add_metrics(session, done.id, 1, {"ssim": 0.9}, "new") == (False, None)
    assert job_lease.add_metrics(session, done.id, 2, {"ssim": 0.9}, "new") == (True, "old")
    assert (done.metrics, done.plan_key) == ({"psnr": 30.0, "ssim": 0.9}, "new")
    job(session, lib, state=CollageState.SUCCEEDED, plan_key="new")  # a rerun shows it too
    assert job_lease.add_metrics(session, done.id, 2, {"x": 1}, "newer") == (True, None)
    assert job_lease.add_metrics(session, done.id, 2, {"x": 2}, "newer") == (True, None)
    unfinished = running(session, lib)
    assert job_lease.add_metrics(session, unfinished.id, 1, {"x": 1}, "p") == (False, None)


# --------------------------------------------------------------------------- prints


def print_of(session: Session, lib, **values) -> PrintJob:
    render = PrintJob(collage_id=job(session, lib, state=CollageState.SUCCEEDED).id,
                      size=4000, **values)
    session.add(render)
    session.commit()
    return render


def test_a_print_is_claimed_with_the_same_lease_and_a_finished_one_is_left_alone(
        session: Session) -> None:
    (lib,) = libraries(session, "A")
    render = print_of(session, lib)
    taken = job_lease.claim_print(session, render.id, worker="w1")
    assert (taken.state, taken.attempts, taken.worker) == (CollageState.RUNNING, 1, "w1")
    assert taken.started_at is not None
    # a print's event stream is its collage's: a print claim publishes nothing
    assert session.scalar(sa.select(sa.func.count()).select_from(JobEvent)) == 0
    assert job_lease.heartbeat(session, render.id, 1, model=PrintJob)
    assert job_lease.finish(session, render.id, 1, CollageState.FAILED, model=PrintJob,
                            error="out of memory")
    session.commit()
    assert job_lease.claim_print(session, render.id, worker="w2") is None
    assert job_lease.claim_print(session, "gone", worker="w2") is None
    assert session.get(PrintJob, render.id).attempts == 1


# --------------------------------------------------------------------------- reconcile


def test_reconcile_sends_again_what_no_worker_holds_and_nothing_else(session: Session, queue,
                                                                     sent) -> None:
    a, b = libraries(session, "A", "B")
    dead = running(session, a, beat=LONG_AGO)
    live = running(session, a)
    lost = job(session, b, enqueued_at=LONG_AGO)  # its message may be lost
    never = job(session, b)  # never sent at all
    job(session, b, enqueued_at=job_lease.now())  # sent just now
    dead_print = print_of(session, a, state=CollageState.RUNNING, attempts=1,
                          heartbeat_at=LONG_AGO)
    print_of(session, b, state=CollageState.RUNNING, attempts=1, heartbeat_at=job_lease.now())
    print_of(session, b, state=CollageState.FAILED, enqueued_at=LONG_AGO)
    session.commit()
    resent = job_lease.reconcile(session, queue, lease=timedelta(seconds=20),
                                 requeue_after=timedelta(minutes=5))
    assert sorted(resent) == sorted([dead.id, lost.id, never.id, dead_print.id])
    assert live.id not in resent
    assert sorted((q, task, args[0]) for q, task, args in sent()) == sorted(
        [("collage", RUN_COLLAGE, dead.id), ("collage", RUN_COLLAGE, lost.id),
         ("collage", RUN_COLLAGE, never.id), ("collage", RENDER_PRINT, dead_print.id)])
    # sent now: a second round right after sends only the dead worker's jobs again
    again = job_lease.reconcile(session, queue, lease=timedelta(seconds=20),
                                requeue_after=timedelta(minutes=5))
    assert sorted(again) == sorted([dead.id, dead_print.id])


def test_reconcile_sends_the_indexing_of_libraries_with_photos_waiting_long(
        session: Session, queue, sent) -> None:
    waiting, fresh, indexed = libraries(session, "A", "B", "C")
    for n in range(2):  # two waiting photos: one message for their library
        photo(session, waiting, n, state=PhotoState.PENDING, created_at=LONG_AGO)
    photo(session, fresh, 2, state=PhotoState.PENDING)
    photo(session, indexed, 3, created_at=LONG_AGO)
    session.commit()
    assert job_lease.reconcile(session, queue) == []
    assert sent() == [("index", INDEX_LIBRARY, [waiting.id])]
