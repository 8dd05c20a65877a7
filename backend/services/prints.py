"""Print renders: a finished collage's plan rendered at print size, as a job.

A print is asked for with ``POST`` (never by a ``GET``), by whoever may make
collages from the library and change the collage (its creator, the team's owners
and editors; not viewers, not read-only tokens). It takes a slot of the
concurrent-jobs quota like a collage, and its size is one of a small set
(:data:`PRINT_SIZES` up to ``Settings.max_print_size``, and the plan's own).
There is one render per collage and size: asking again returns the same job
(a failed one is queued again).
"""

from __future__ import annotations

import json

import sqlalchemy as sa
from sqlalchemy.orm import Session

from backend.db.models import Collage, CollageState, PrintJob
from backend.queue import RENDER_PRINT, TaskQueue
from backend.services import access, job_slots
from backend.services.access import Action, Principal
from backend.services.errors import Conflict, InvalidInput, NotFound
from backend.services.job_lease import now
from backend.settings import Settings
from backend.storage import Storage

#: Long sides (px) a print may have, besides the plan's own size.
PRINT_SIZES = (4000, 8000, 12000, 16000)


def _finished(job: Collage) -> None:
    if job.state != CollageState.SUCCEEDED:
        raise Conflict("only a finished collage can be rendered for print", code="not_ready",
                       details={"state": job.state.value})


def plan_size(storage: Storage, job: Collage) -> int:
    """The long side of the collage's plan (its own size, at working resolution)."""
    plan = json.loads(storage.read_bytes(job.plan_key))
    return max(int(v) for v in plan["size"])


def allowed_sizes(settings: Settings, own: int) -> list[int]:
    """The print sizes one may ask for: the fixed set up to the install's limit, and
    the plan's own size."""
    return sorted({s for s in PRINT_SIZES if s <= settings.max_print_size} | {own})


def request_print(session: Session, principal: Principal, settings: Settings,
                  storage: Storage, collage_id: str, size: int) -> tuple[PrintJob, bool]:
    """The print render of ``size`` px (long side): the existing one (``False``), or a
    new or failed one queued now (``True``: the caller commits, then :func:`enqueue`)."""
    job = access.collage(session, principal, collage_id, Action.WRITE)
    library = access.library(session, principal, job.library_id, Action.USE)
    _finished(job)
    sizes = allowed_sizes(settings, plan_size(storage, job))
    if size not in sizes:
        msg = f"print size must be one of {', '.join(map(str, sizes))} px, got {size}"
        raise InvalidInput(msg, code="invalid_parameter",
                           details={"parameter": "size", "allowed": sizes})
    job_slots.lock(session, library)  # one render per size, even for requests at once
    existing = session.scalar(sa.select(PrintJob).where(PrintJob.collage_id == job.id,
                                                        PrintJob.size == size))
    if existing is not None and existing.state != CollageState.FAILED:
        return existing, False
    job_slots.reserve(session, settings, library)
    render = existing or PrintJob(collage_id=job.id, size=size)
    render.state, render.error, render.progress = CollageState.QUEUED, None, 0.0
    render.finished_at, render.heartbeat_at = None, None
    render.created_by, render.enqueued_at = principal.user_id, now()
    session.add(render)
    session.flush()
    return render, True


def enqueue(queue: TaskQueue, render: PrintJob) -> None:
    """Send the render's task (the caller has committed the row)."""
    queue.send(RENDER_PRINT, [render.id])


def list_prints(session: Session, principal: Principal, collage_id: str
                ) -> tuple[Collage, list[PrintJob]]:
    """The collage and its print renders, smallest first (any reader may see them)."""
    job = access.collage(session, principal, collage_id, Action.READ)
    rows = session.scalars(sa.select(PrintJob).where(PrintJob.collage_id == job.id)
                           .order_by(PrintJob.size))
    return job, list(rows)


def finished_print(session: Session, principal: Principal, collage_id: str,
                   size: int) -> PrintJob:
    """The finished render of ``size`` to download: never starts one. :class:`NotFound`
    if none was asked for, :class:`Conflict` (with its state) while it is not done."""
    job = access.collage(session, principal, collage_id, Action.READ)
    render = session.scalar(sa.select(PrintJob).where(PrintJob.collage_id == job.id,
                                                      PrintJob.size == size))
    if render is None:
        msg = f"no print of {size} px was asked for: POST /collages/{job.id}/prints first"
        raise NotFound(msg, code="print_not_found")
    if render.state != CollageState.SUCCEEDED or render.result_key is None:
        raise Conflict(f"the print of {size} px is {render.state.value}, not finished",
                       code="not_ready", details={"state": render.state.value})
    return render
