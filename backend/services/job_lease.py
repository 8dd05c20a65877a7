"""The worker's side of the job row: claim with a lease, heartbeat, finish, fair
order and reconciliation.

The job row is the truth about a job's state. A worker *claims* a job with a
compare-and-set on ``attempts``; while it runs, it renews ``heartbeat_at``; a
job found running with a stale heartbeat has lost its worker and is taken over.
A delivery runs the fairest queued job (round-robin between teams), not
necessarily its own: the queue order is the database's, not the broker's.
Print renders (:class:`PrintJob`) are held with the same lease; a delivery of a
print runs that print (they are few and short, so no fair order between them).
"""

from __future__ import annotations

from datetime import UTC, datetime, timedelta
from typing import Any

import sqlalchemy as sa
from sqlalchemy.orm import Session

from backend import events
from backend.db.models import Collage, CollageState, Library, Photo, PhotoState, PrintJob
from backend.queue import INDEX_LIBRARY, RENDER_PRINT, RUN_COLLAGE, TaskQueue

#: A running job whose heartbeat is older than this has lost its worker (default;
#: ``Settings.job_lease_seconds``). The worker renews it every lease / 5.
LEASE = timedelta(seconds=20)
#: A queued job whose task was sent longer ago than this is sent again.
REQUEUE_AFTER = timedelta(minutes=5)

#: A job row with a lease, and the model of such rows.
Leased = Collage | PrintJob
LeasedModel = type[Collage] | type[PrintJob]
#: The task that runs each kind of job.
_TASKS: tuple[tuple[LeasedModel, str], ...] = ((Collage, RUN_COLLAGE), (PrintJob, RENDER_PRINT))


def now() -> datetime:
    """The current time, timezone-aware UTC (every timestamp of the job row)."""
    return datetime.now(UTC)


def _lost(model: LeasedModel, stale: datetime) -> sa.ColumnElement[bool]:
    """Rows of ``model`` running with a heartbeat older than ``stale``: their worker died."""
    return sa.and_(model.state == CollageState.RUNNING,
                   sa.or_(model.heartbeat_at.is_(None), model.heartbeat_at < stale))


def _unheld(model: LeasedModel, stale: datetime, old: datetime) -> sa.ColumnElement[bool]:
    """Rows of ``model`` no worker holds: running with a stale heartbeat, or queued and
    sent before ``old``."""
    return sa.or_(
        _lost(model, stale),
        sa.and_(model.state == CollageState.QUEUED,
                sa.or_(model.enqueued_at.is_(None), model.enqueued_at < old)))


def reconcile(session: Session, queue: TaskQueue, *, lease: timedelta = LEASE,
              requeue_after: timedelta = REQUEUE_AFTER) -> list[str]:
    """Send again the tasks of jobs (collages and prints) that no worker holds: running
    ones whose heartbeat is older than the lease (their worker died), queued ones sent
    longer ago than ``requeue_after`` (the broker may have lost the message: a Redis
    restart). A duplicate delivery finds the job taken or finished and does nothing."""
    stale = now() - lease
    old = now() - requeue_after
    sent = []
    for model, task in _TASKS:
        for job in session.scalars(sa.select(model).where(_unheld(model, stale, old))):
            queue.send(task, [job.id])
            job.enqueued_at = now()
            sent.append(job.id)
    session.commit()
    # photos waiting since before then: their indexing task may be lost too (idempotent)
    waiting = session.scalars(sa.select(Photo.library_id).distinct().where(
        Photo.state == PhotoState.PENDING, Photo.created_at < old))
    for library_id in waiting:
        queue.send(INDEX_LIBRARY, [library_id])
    return sent

class Busy(Exception):
    """Another live worker holds the job; retry this delivery later."""


def heartbeat_interval(lease: timedelta) -> float:
    return lease.total_seconds() / 5.0


def fair_order(session: Session) -> list[Collage]:
    """Queued jobs, the one to run next first: round-robin between quota spaces (a
    team, or a person's own libraries). A space with fewer running jobs goes first,
    then the one whose last job started longest ago, then the oldest job; so 5 jobs
    from team A queued before 5 from B start A, B, A, B, ... not A x 5."""
    space = sa.func.coalesce(Library.team_id, Library.owner_id)
    queued = session.execute(
        sa.select(Collage, space).join(Library, Library.id == Collage.library_id)
        .where(Collage.state == CollageState.QUEUED, Collage.cancel_requested.is_(False))
        .order_by(Collage.created_at, Collage.id)).all()
    if not queued:
        return []
    running: dict[Any, int] = {}
    last_start: dict[Any, datetime] = {}
    rows = session.execute(
        sa.select(space, Collage.state, sa.func.count(), sa.func.max(Collage.started_at))
        .join(Library, Library.id == Collage.library_id)
        .where(Collage.started_at.is_not(None),
               space.in_({key for _job, key in queued}))  # only the spaces waiting
        .group_by(space, Collage.state))
    for key, state, count, started in rows:
        if state == CollageState.RUNNING:
            running[key] = running.get(key, 0) + count
        if started is not None:
            last_start[key] = max(last_start.get(key, started), started)
    never = datetime.min.replace(tzinfo=UTC)
    order = sorted(range(len(queued)), key=lambda i: (
        running.get(queued[i][1], 0), last_start.get(queued[i][1], never), i))
    return [queued[i][0] for i in order]


def _stale_jobs(session: Session, lease: timedelta) -> list[Collage]:
    """Running jobs whose worker stopped renewing the lease, longest silent first."""
    return list(session.scalars(
        sa.select(Collage).where(_lost(Collage, now() - lease)).order_by(Collage.heartbeat_at)))


def claim(session: Session, collage_id: str, *, lease: timedelta = LEASE,
          worker: str | None = None) -> Collage | None:
    """Take a job for this delivery (committed); None if there is nothing to do.

    A delivery is a turn of a worker, not a promise to run its own job: it takes
    over a job whose worker died, else the fairest queued job (:func:`fair_order`),
    which need not be ``collage_id``: every job has its own message, so the
    message of the job run here runs another one later. Raises :class:`Busy` when
    ``collage_id`` is held by another live worker and nothing else is waiting.
    """
    for candidate in [*_stale_jobs(session, lease), *fair_order(session)]:
        if candidate.cancel_requested:  # its worker died before it could stop
            mark_finished(candidate, CollageState.CANCELLED)
            events.publish(session, candidate.id, events.CancelledEvent())
            session.commit()
        elif _take(session, candidate, worker, lease):
            return candidate
    job = session.get(Collage, collage_id, populate_existing=True)
    if job is not None and job.state == CollageState.RUNNING:
        raise Busy(collage_id)  # if its worker dies, this delivery takes it over
    return None


def claim_print(session: Session, print_id: str, *, lease: timedelta = LEASE,
                worker: str | None = None) -> PrintJob | None:
    """Take the print render for this delivery (committed); None if it is finished,
    gone or just taken by another delivery. Raises :class:`Busy` while another live
    worker holds it (if that worker dies, this delivery takes it over)."""
    job = session.get(PrintJob, print_id, populate_existing=True)
    if job is None or CollageState(job.state).finished:
        return None
    fresh = job.heartbeat_at is not None and job.heartbeat_at >= now() - lease
    if job.state == CollageState.RUNNING and fresh:
        raise Busy(print_id)
    return job if _take(session, job, worker, lease) else None


def _take(session: Session, job: Leased, worker: str | None, lease: timedelta = LEASE) -> bool:
    """Compare-and-set on ``attempts``: True if this delivery now owns ``job``, which must
    still be queued, or running with a heartbeat older than ``lease`` (its worker died).

    The check is the update's own condition: ``job`` may have been read again since it was
    chosen (a rollback expires it) and been taken by another delivery in between, so what
    is loaded says nothing about whether a live worker holds it.
    """
    model = type(job)
    seen = job.attempts
    free = sa.or_(model.state == CollageState.QUEUED, _lost(model, now() - lease))
    values: dict[str, Any] = {"state": CollageState.RUNNING, "attempts": seen + 1,
                              "heartbeat_at": now(), "started_at": job.started_at or now(),
                              "error": None, "worker": worker}
    if model is Collage:
        values["stage"] = "starting"
    claimed = session.execute(
        sa.update(model)
        .where(model.id == job.id, model.attempts == seen, free)
        .values(**values)
    ).rowcount
    if claimed != 1:
        session.rollback()
        return False
    if model is Collage:
        events.publish(session, job.id, events.StateEvent(state="running", attempt=seen + 1))
    session.commit()
    session.refresh(job)
    return True


def _owned(model: LeasedModel, job_id: str, attempt: int) -> list[Any]:
    return [model.id == job_id, model.attempts == attempt,
            model.state == CollageState.RUNNING]


def heartbeat(session: Session, job_id: str, attempt: int, *,
              model: LeasedModel = Collage) -> bool:
    """Renew the lease; False if this attempt no longer owns the job (or it is cancelled)."""
    result = session.execute(sa.update(model).where(*_owned(model, job_id, attempt))
                             .values(heartbeat_at=now()))
    session.commit()
    if result.rowcount != 1:
        return False
    if model is not Collage:
        return True
    return not session.scalar(sa.select(Collage.cancel_requested).where(Collage.id == job_id))


def collage_heartbeat(session: Session, job_id: str, attempt: int) -> str:
    """Renew a running collage's lease: ``"held"``, ``"cancelled"`` (a cancel was
    requested while this attempt runs it) or ``"lost"`` (another attempt has it, or the
    job is gone)."""
    owned = heartbeat(session, job_id, attempt)
    job = session.get(Collage, job_id)
    if job is None or (not owned and not (job.cancel_requested and job.attempts == attempt)):
        return "lost"
    return "cancelled" if not owned or job.cancel_requested else "held"


def update_progress(session: Session, job_id: str, attempt: int, *,
                    model: LeasedModel = Collage, **values: Any) -> bool:
    """Write stage/progress/level of this attempt (the caller commits); False if the
    attempt no longer owns the job or a cancel was requested (every progress point is
    a cancellation point). Renews the lease."""
    where = _owned(model, job_id, attempt)
    if model is Collage:
        where.append(Collage.cancel_requested.is_(False))
    result = session.execute(sa.update(model).where(*where).values(heartbeat_at=now(), **values))
    return result.rowcount == 1


def mark_finished(job: Leased, state: CollageState, **values: Any) -> None:
    """Set a loaded job finished in ``state`` (the caller flushes)."""
    job.state = state
    job.finished_at = now()
    job.heartbeat_at = None
    for name, value in values.items():
        setattr(job, name, value)


def finish(session: Session, job_id: str, attempt: int, state: CollageState, *,
           model: LeasedModel = Collage, **values: Any) -> bool:
    """Mark this attempt's job finished (the caller publishes the event and commits)."""
    result = session.execute(
        sa.update(model).where(*_owned(model, job_id, attempt))
        .values(state=state, finished_at=now(), heartbeat_at=None, **values))
    return result.rowcount == 1


def add_metrics(session: Session, job_id: str, attempt: int, extra: dict[str, Any],
                plan_key: str) -> tuple[bool, str | None]:
    """Merge ``extra`` into a succeeded job's metrics and point it at the plan that holds
    them (a measure taken after the collage was published; the caller commits, then
    deletes the plan it replaced). ``(done, replaced plan key)``; not done if the job is
    gone, not succeeded, or was since run by another attempt."""
    job = session.get(Collage, job_id)
    if job is None or job.state != CollageState.SUCCEEDED or job.attempts != attempt:
        return False, None
    replaced = job.plan_key if job.plan_key != plan_key else None
    job.metrics = {**(job.metrics or {}), **extra}
    job.plan_key = plan_key
    if replaced is not None and session.scalar(sa.select(Collage.id).where(
            Collage.plan_key == replaced, Collage.id != job_id).limit(1)):
        replaced = None  # content-addressed: another job (a rerun) still shows that plan
    return True, replaced
