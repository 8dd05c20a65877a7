"""What one attempt at a collage writes: its progress and events, its passes, its plan's
photos, and how it ends.

Every write is the attempt's (:mod:`backend.services.job_lease` guards it): a function
that changes the job answers whether this attempt still owns it, and writes nothing when
it does not. The caller commits (or rolls back what a lost attempt began).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import sqlalchemy as sa
from sqlalchemy.orm import Session

from backend import events
from backend.db.models import Collage, CollagePass, CollageState, Photo, PhotoState
from backend.services import job_lease


def report(session: Session, job_id: str, attempt: int, event: events.JobPayload | None,
           **values: Any) -> bool:
    """Write the job's ``values`` (stage, progress, level) and publish ``event``; False
    (nothing written) when the attempt lost the job or a cancel was requested."""
    if not job_lease.update_progress(session, job_id, attempt, **values):
        return False
    if event is not None:
        events.publish(session, job_id, event)
    return True


def pending_photos(session: Session, library_id: str) -> int:
    """How many of the library's photos still wait to be indexed."""
    return session.scalar(sa.select(sa.func.count()).where(
        Photo.library_id == library_id, Photo.state == PhotoState.PENDING)) or 0


def record_pass(session: Session, job_id: str, attempt: int, record: events.PassRecord,
                files: Mapping[str, str | None], event: events.PassEvent, *,
                progress: float) -> bool:
    """Store the pass (``files``: its ``image_key``, ``error_map_key``, ``active_key``) and
    the job's progress; publish ``event`` unless an earlier attempt published this pass
    (the seed makes it the same). False (nothing to keep) when the attempt lost the job."""
    row = session.scalar(sa.select(CollagePass).where(
        CollagePass.collage_id == job_id, CollagePass.level == record.level))
    published = row is not None
    if row is None:
        row = CollagePass(collage_id=job_id, level=record.level, **files)
        session.add(row)
    else:
        for name, value in files.items():
            setattr(row, name, value)
    row.metrics = record.model_dump()
    return report(session, job_id, attempt, None if published else event, progress=progress)


def plan_of(session: Session, job_id: str, plan: Mapping[str, Any],
            **extra: Any) -> dict[str, Any]:
    """The engine's ``plan`` of the job with each tile's photo id and name (from the
    library's rows; the engine knows photos by content hash), the job's seed, preset,
    library and target, and ``extra``."""
    job = session.get(Collage, job_id)
    photos = {sha: (pid, name) for pid, sha, name in session.execute(
        sa.select(Photo.id, Photo.sha256, Photo.original_name)
        .where(Photo.library_id == job.library_id))}
    tiles = []
    for tile in plan["tiles"]:
        photo = dict(tile["photo"])
        pid, name = photos.get(photo["sha256"], (None, photo["name"]))
        tiles.append({**tile, "photo": {**photo, "id": pid, "name": name}})
    return {**plan, "tiles": tiles, **extra, "seed": job.seed, "preset": job.preset,
            "library_id": job.library_id, "target_id": job.target_id, "collage_id": job_id}


def succeed(session: Session, job_id: str, attempt: int, metrics: dict[str, Any],
            **values: Any) -> bool:
    """The attempt's job succeeded with ``metrics`` and ``values`` (its files' keys, its
    timings); publishes ``done``. False when the attempt lost the job."""
    if not job_lease.finish(session, job_id, attempt, CollageState.SUCCEEDED, metrics=metrics,
                            progress=1.0, stage="done", **values):
        return False
    events.publish(session, job_id, events.DoneEvent(metrics=metrics))
    return True


def fail(session: Session, job_id: str, attempt: int, reason: str) -> None:
    """The attempt's job failed for ``reason`` (words a person can act on)."""
    if job_lease.finish(session, job_id, attempt, CollageState.FAILED, error=reason,
                        stage="failed"):
        events.publish(session, job_id, events.FailedEvent(reason=reason))


def cancelled(session: Session, job_id: str, attempt: int) -> None:
    """The attempt stopped its job at a cancel request."""
    if job_lease.finish(session, job_id, attempt, CollageState.CANCELLED, stage="cancelled"):
        events.publish(session, job_id, events.CancelledEvent())
