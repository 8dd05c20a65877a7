"""Collage jobs: targets, creating and listing jobs, cancel, rerun, print renders,
and the worker's side of the job row (claim with a lease, heartbeat, finish).

The job row is the truth about a job's state. A worker *claims* a job with a
compare-and-set on ``attempts``; while it runs, it renews ``heartbeat_at``; a
job found running with a stale heartbeat has lost its worker and is taken over.
A delivery runs the fairest queued job (round-robin between teams), not
necessarily its own: the queue order is the database's, not the broker's.
"""

from __future__ import annotations

import random
import re
from collections.abc import Mapping
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta
from typing import Any, BinaryIO

import sqlalchemy as sa
from sqlalchemy.orm import Session

from backend import events
from backend.db.models import (
    Collage,
    CollageState,
    Library,
    Photo,
    PhotoState,
    PrintJob,
    Target,
    Team,
)
from backend.queue import INDEX_LIBRARY, RENDER_PRINT, RUN_COLLAGE, TaskQueue
from backend.services import access, teams
from backend.services.access import Action, Principal
from backend.services.errors import Conflict, InvalidInput, NotFound, TooManyJobs
from backend.services.images import inspect_image
from backend.settings import Settings
from backend.storage import ObjectTooLarge, Storage
from backend.storage.base import digest_of
from worker.engine.params import PRESETS, json_schema, make_params

#: A running job whose heartbeat is older than this has lost its worker (default;
#: ``Settings.job_lease_seconds``). The worker renews it every lease / 5.
LEASE = timedelta(seconds=20)
MIN_PHOTOS = 2
_PARAMETER = re.compile(r"parameter '(\w+)'")


def now() -> datetime:
    return datetime.now(UTC)


# --------------------------------------------------------------------------- parameters


def parameter_schema() -> dict[str, Any]:
    """The engine's parameter schema, defaults and presets, for the UI."""
    return json_schema()


def validate_params(values: Mapping[str, Any] | None, preset: str) -> dict[str, Any]:
    """Validated engine parameters as a dict; :class:`InvalidInput` names the parameter."""
    if preset not in PRESETS:
        msg = f"unknown preset {preset!r}; choose one of {', '.join(PRESETS)}"
        raise InvalidInput(msg, code="invalid_preset", details={"parameter": "preset"})
    try:
        return make_params(dict(values or {}), preset=preset).to_dict()
    except ValueError as exc:
        found = _PARAMETER.search(str(exc))
        details = {"parameter": found.group(1)} if found else {}
        raise InvalidInput(str(exc), code="invalid_parameter", details=details) from None


# --------------------------------------------------------------------------- targets


def add_target(session: Session, storage: Storage, settings: Settings, name: str,
               stream: BinaryIO, *, owner_id: str | None = None) -> Target:
    """Store an uploaded target image (the same bytes are stored once)."""
    try:
        key = storage.put_stream(stream, suffix="", max_bytes=settings.max_image_bytes)
    except ObjectTooLarge:
        msg = f"the target is larger than the limit of {settings.max_image_bytes:,} bytes"
        raise InvalidInput(msg, code="target_too_large", details={"field": "target"}) from None
    try:
        info = inspect_image(storage.path(key), max_pixels=settings.max_target_pixels)
    except InvalidInput as exc:
        if not session.scalar(sa.select(sa.func.count()).where(Target.key == key)):
            storage.delete(key)
        raise InvalidInput(f"target {name!r}: {exc.message}", code=exc.code,
                           details={"field": "target"}) from None
    target = Target(sha256=digest_of(key), key=key, name=(name or "target")[-255:],
                    width=info.width, height=info.height, owner_id=owner_id)
    session.add(target)
    session.flush()
    return target


def list_targets(session: Session, principal: Principal, *, offset: int = 0,
                 limit: int = 50) -> tuple[list[Target], int]:
    where = access.visible_targets(principal)
    query = (sa.select(Target).where(where).order_by(Target.created_at.desc(), Target.id)
             .offset(offset).limit(limit))
    total = session.scalar(sa.select(sa.func.count()).select_from(Target).where(where)) or 0
    return list(session.scalars(query)), total


# --------------------------------------------------------------------------- jobs


def label_png(storage: Storage, job: Collage) -> bytes:
    """The job's label map as an 8-bit RGB PNG (tile index = R + 256 G) for canvases."""
    import io

    import numpy as np
    from PIL import Image

    with storage.open(job.layers_key) as handle:
        labels = np.load(io.BytesIO(handle.read()))["labels"].astype(np.int64)
    rgb = np.zeros((*labels.shape, 3), np.uint8)
    rgb[..., 0] = labels & 0xFF
    rgb[..., 1] = (labels >> 8) & 0xFF
    out = io.BytesIO()
    Image.fromarray(rgb).save(out, "PNG", compress_level=6)
    return out.getvalue()


@dataclass(frozen=True, slots=True)
class JobRequest:
    library_id: str
    params: Mapping[str, Any]
    preset: str = "balanced"
    seed: int | None = None
    target_id: str | None = None


def _active_jobs(session: Session) -> int:
    query = sa.select(sa.func.count()).where(
        Collage.state.in_([CollageState.QUEUED, CollageState.RUNNING]))
    return session.scalar(query) or 0


def create_collage(session: Session, principal: Principal, settings: Settings,
                   request: JobRequest, target: Target, *,
                   parent_id: str | None = None) -> Collage:
    """A queued job (the caller commits, then :func:`enqueue`)."""
    library = access.library(session, principal, request.library_id, Action.USE)
    params = validate_params(request.params, request.preset)
    indexed = session.scalar(sa.select(sa.func.count()).where(
        Photo.library_id == library.id, Photo.state == PhotoState.INDEXED)) or 0
    pending = session.scalar(sa.select(sa.func.count()).where(
        Photo.library_id == library.id, Photo.state == PhotoState.PENDING)) or 0
    if indexed + pending < MIN_PHOTOS:
        msg = (f"library {library.name!r} has {indexed} indexed photo(s); a collage needs at "
               f"least {MIN_PHOTOS}: upload more photos first")
        raise Conflict(msg, code="library_too_small", details={"field": "library_id"})
    team = session.get(Team, library.team_id) if library.team_id else None
    allowed_jobs = teams.quota(settings, team).max_concurrent_jobs
    if teams.active_jobs(session, library) >= allowed_jobs:
        space = "the team's" if team else "your"
        msg = (f"{space} quota of {allowed_jobs} concurrent jobs is used up; try again when "
               "one has finished")
        raise TooManyJobs(msg, code="quota_exceeded")
    if _active_jobs(session) >= settings.max_concurrent_jobs:
        msg = (f"{settings.max_concurrent_jobs} jobs are already queued or running; "
               "try again when one has finished")
        raise TooManyJobs(msg)
    if request.seed is not None and not 0 <= request.seed < 2**63:
        raise InvalidInput("seed must be in [0, 2**63)", code="invalid_parameter",
                           details={"parameter": "seed"})
    seed = request.seed if request.seed is not None else random.SystemRandom().randrange(2**31)
    job = Collage(library_id=library.id, params=params, preset=request.preset, seed=seed,
                  target_key=target.key, target_id=target.id, parent_id=parent_id,
                  created_by=principal.user_id, enqueued_at=now(),
                  levels=int(params["levels"]))
    session.add(job)
    session.flush()
    events.publish(session, job.id, events.StateEvent(state="queued"))
    return job


def enqueue(queue: TaskQueue, job: Collage) -> None:
    """Send the job's task (the caller has committed the row)."""
    queue.send(RUN_COLLAGE, [job.id])


#: A queued job whose task was sent longer ago than this is sent again.
REQUEUE_AFTER = timedelta(minutes=5)


def reconcile(session: Session, queue: TaskQueue, *, lease: timedelta = LEASE,
              requeue_after: timedelta = REQUEUE_AFTER) -> list[str]:
    """Send again the tasks of jobs that no worker holds: running ones whose heartbeat
    is older than the lease (their worker died), queued ones sent longer ago than
    ``requeue_after`` (the broker may have lost the message: a Redis restart). A
    duplicate delivery finds the job taken or finished and does nothing."""
    stale = now() - lease
    old = now() - requeue_after
    query = sa.select(Collage).where(sa.or_(
        sa.and_(Collage.state == CollageState.RUNNING,
                sa.or_(Collage.heartbeat_at.is_(None), Collage.heartbeat_at < stale)),
        sa.and_(Collage.state == CollageState.QUEUED,
                sa.or_(Collage.enqueued_at.is_(None), Collage.enqueued_at < old))))
    sent = []
    for job in session.scalars(query):
        enqueue(queue, job)
        job.enqueued_at = now()
        sent.append(job.id)
    session.commit()
    # photos waiting since before then: their indexing task may be lost too (idempotent)
    waiting = session.scalars(sa.select(Photo.library_id).distinct().where(
        Photo.state == PhotoState.PENDING, Photo.created_at < old))
    for library_id in waiting:
        queue.send(INDEX_LIBRARY, [library_id])
    return sent


def list_collages(session: Session, principal: Principal, *, offset: int = 0,
                  limit: int = 50, library_id: str | None = None
                  ) -> tuple[list[Collage], int]:
    where = [access.visible_collages(principal)]
    if library_id is not None:
        where.append(Collage.library_id == library_id)
    query = (sa.select(Collage).where(*where).order_by(Collage.created_at.desc(), Collage.id)
             .offset(offset).limit(limit))
    rows = list(session.scalars(query))
    total = session.scalar(sa.select(sa.func.count()).select_from(Collage).where(*where)) or 0
    return rows, total


def cancel(session: Session, principal: Principal, collage_id: str) -> Collage:
    """Cancel at once if queued; a running job stops at its worker's next progress point."""
    job = access.collage(session, principal, collage_id, Action.WRITE)
    if CollageState(job.state).finished:
        msg = f"the job has already {job.state.value}"
        raise Conflict(msg, code="job_finished")
    if job.state == CollageState.QUEUED:
        _finish(job, CollageState.CANCELLED)
        events.publish(session, job.id, events.CancelledEvent())
    else:
        job.cancel_requested = True
    session.flush()
    return job


def rerun(session: Session, principal: Principal, settings: Settings, collage_id: str,
          changes: Mapping[str, Any], *, preset: str | None = None,
          seed: int | None = None, keep_seed: bool = True) -> Collage:
    """A new job with this one's target, library and parameters, ``changes`` applied."""
    job = access.collage(session, principal, collage_id, Action.USE)
    target = session.get(Target, job.target_id) if job.target_id else None
    if target is None:
        raise NotFound("the target of this collage is gone", code="target_not_found")
    # this job's resolved parameters, or a fresh preset, with the changes on top
    params = (dict(job.params) if preset is None else {}) | dict(changes)
    preset = preset or job.preset
    new_seed = seed if seed is not None else (job.seed if keep_seed else None)
    request = JobRequest(library_id=job.library_id, params=params, preset=preset,
                         seed=new_seed, target_id=target.id)
    return create_collage(session, principal, settings, request, target, parent_id=job.id)


def request_print(session: Session, principal: Principal, settings: Settings,
                  collage_id: str, size: int) -> tuple[PrintJob, bool]:
    """The print render of ``size`` px (long side): existing, or new and to be queued."""
    job = access.collage(session, principal, collage_id, Action.READ)
    if job.state != CollageState.SUCCEEDED:
        raise Conflict("only a finished collage can be rendered for print", code="not_ready")
    if not 256 <= size <= settings.max_print_size:
        msg = f"print size must be in [256, {settings.max_print_size}], got {size}"
        raise InvalidInput(msg, code="invalid_parameter", details={"parameter": "size"})
    existing = session.scalar(sa.select(PrintJob).where(PrintJob.collage_id == job.id,
                                                        PrintJob.size == size))
    if existing is not None and existing.state != CollageState.FAILED:
        return existing, False
    if existing is not None:
        existing.state, existing.error, existing.finished_at = CollageState.QUEUED, None, None
        session.flush()
        return existing, True
    render = PrintJob(collage_id=job.id, size=size)
    session.add(render)
    session.flush()
    return render, True


def enqueue_print(queue: TaskQueue, render: PrintJob) -> None:
    queue.send(RENDER_PRINT, [render.id])


# --------------------------------------------------------------------------- worker side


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
        sa.select(Collage).where(Collage.state == CollageState.RUNNING,
                                 sa.or_(Collage.heartbeat_at.is_(None),
                                        Collage.heartbeat_at < now() - lease))
        .order_by(Collage.heartbeat_at)))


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
            _finish(candidate, CollageState.CANCELLED)
            events.publish(session, candidate.id, events.CancelledEvent())
            session.commit()
        elif _take(session, candidate, worker):
            return candidate
    job = session.get(Collage, collage_id, populate_existing=True)
    if job is not None and job.state == CollageState.RUNNING:
        raise Busy(collage_id)  # if its worker dies, this delivery takes it over
    return None


def _take(session: Session, job: Collage, worker: str | None) -> bool:
    """Compare-and-set on ``attempts``: True if this delivery now owns ``job``."""
    seen = job.attempts
    claimed = session.execute(
        sa.update(Collage)
        .where(Collage.id == job.id, Collage.attempts == seen,
               Collage.state.in_([CollageState.QUEUED, CollageState.RUNNING]))
        .values(state=CollageState.RUNNING, attempts=seen + 1, heartbeat_at=now(),
                started_at=job.started_at or now(), stage="starting", error=None,
                worker=worker)
    ).rowcount
    if claimed != 1:
        session.rollback()
        return False
    events.publish(session, job.id, events.StateEvent(state="running", attempt=seen + 1))
    session.commit()
    session.refresh(job)
    return True


def _owned(job_id: str, attempt: int) -> list[Any]:
    return [Collage.id == job_id, Collage.attempts == attempt,
            Collage.state == CollageState.RUNNING]


def heartbeat(session: Session, job_id: str, attempt: int) -> bool:
    """Renew the lease; False if this attempt no longer owns the job (or it is cancelled)."""
    result = session.execute(sa.update(Collage).where(*_owned(job_id, attempt))
                             .values(heartbeat_at=now()))
    session.commit()
    if result.rowcount != 1:
        return False
    return not session.scalar(sa.select(Collage.cancel_requested).where(Collage.id == job_id))


def update_progress(session: Session, job_id: str, attempt: int, **values: Any) -> bool:
    """Write stage/progress/level of this attempt (the caller commits); False if the
    attempt no longer owns the job or a cancel was requested (every progress point is
    a cancellation point)."""
    result = session.execute(sa.update(Collage)
                             .where(*_owned(job_id, attempt), Collage.cancel_requested.is_(False))
                             .values(heartbeat_at=now(), **values))
    return result.rowcount == 1


def _finish(job: Collage, state: CollageState, **values: Any) -> None:
    job.state = state
    job.finished_at = now()
    job.heartbeat_at = None
    for name, value in values.items():
        setattr(job, name, value)


def finish(session: Session, job_id: str, attempt: int, state: CollageState,
           **values: Any) -> bool:
    """Mark this attempt's job finished (the caller publishes the event and commits)."""
    result = session.execute(
        sa.update(Collage).where(*_owned(job_id, attempt))
        .values(state=state, finished_at=now(), heartbeat_at=None, **values))
    return result.rowcount == 1


def add_metrics(session: Session, job_id: str, attempt: int, extra: dict[str, Any],
                plan_key: str) -> bool:
    """Merge ``extra`` into a succeeded job's metrics and point it at the plan that holds
    them (a measure taken after the collage was published; the caller commits). False if
    the job is gone, not succeeded, or was since run by another attempt."""
    job = session.get(Collage, job_id)
    if job is None or job.state != CollageState.SUCCEEDED or job.attempts != attempt:
        return False
    job.metrics = {**(job.metrics or {}), **extra}
    job.plan_key = plan_key
    return True
