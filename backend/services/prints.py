"""Print renders: a finished collage's plan rendered at print size."""

from __future__ import annotations

import sqlalchemy as sa
from sqlalchemy.orm import Session

from backend.db.models import CollageState, PrintJob
from backend.queue import RENDER_PRINT, TaskQueue
from backend.services import access
from backend.services.access import Action, Principal
from backend.services.errors import Conflict, InvalidInput
from backend.settings import Settings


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

