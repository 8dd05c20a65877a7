"""Job events: one discriminated union of payloads, persisted in ``job_events``.

The table is the transport: a worker appends rows, an SSE stream tails them by
id (``WHERE collage_id = ? AND id > ?``), so a reconnecting client with
``Last-Event-ID`` misses nothing, in the embedded default (no Redis) as well as
scaled out. The job row, not this stream, is the truth about the job's state.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

import sqlalchemy as sa
from pydantic import BaseModel, Field, TypeAdapter
from sqlalchemy.orm import Session

from backend.db.models import JobEvent


class _Event(BaseModel):
    model_config = {"extra": "forbid"}


class StateEvent(_Event):
    """The job changed state (``queued``, ``running``), with its attempt number."""

    type: Literal["state"] = "state"
    state: str
    attempt: int = 0


class StageEvent(_Event):
    type: Literal["stage"] = "stage"
    stage: str
    level: int | None = None
    percent: float


class ProgressEvent(_Event):
    type: Literal["progress"] = "progress"
    stage: str
    level: int | None = None
    done: int
    total: int
    percent: float


class PassEvent(_Event):
    """Pass ``level`` (0-based) of ``levels`` is published; ``urls`` of its images."""

    type: Literal["pass"] = "pass"
    level: int
    levels: int
    tiles: int
    refined: int
    next_active: int
    metrics: dict[str, Any]
    urls: dict[str, str]
    percent: float


class DoneEvent(_Event):
    type: Literal["done"] = "done"
    urls: dict[str, str]
    metrics: dict[str, Any]


class FailedEvent(_Event):
    type: Literal["failed"] = "failed"
    reason: str


class CancelledEvent(_Event):
    type: Literal["cancelled"] = "cancelled"


Event = Annotated[
    StateEvent | StageEvent | ProgressEvent | PassEvent | DoneEvent | FailedEvent
    | CancelledEvent,
    Field(discriminator="type"),
]
EVENT_ADAPTER: TypeAdapter[Event] = TypeAdapter(Event)
#: After one of these, a stream ends.
TERMINAL = frozenset({"done", "failed", "cancelled"})


def collage_urls(collage_id: str) -> dict[str, str]:
    base = f"/collages/{collage_id}"
    return {"result": f"{base}/result.png", "plan": f"{base}/plan", "job": base,
            "animation": f"{base}/animation.gif"}


def pass_urls(collage_id: str, level: int, *, active: bool) -> dict[str, str]:
    base = f"/collages/{collage_id}/passes/{level}"
    urls = {"collage": f"{base}/collage.png", "error": f"{base}/error.png"}
    if active:
        urls["tiles"] = f"{base}/tiles.png"
    return urls


def publish(session: Session, collage_id: str, event: _Event) -> JobEvent:
    """Append ``event`` to the job's stream (committed with the caller's transaction)."""
    row = JobEvent(collage_id=collage_id, type=event.type,
                   payload=event.model_dump(mode="json", exclude={"type"}))
    session.add(row)
    return row


def read_after(session: Session, collage_id: str, after: int, *,
               limit: int = 500) -> list[JobEvent]:
    """The job's events with id > ``after``, oldest first."""
    query = (sa.select(JobEvent)
             .where(JobEvent.collage_id == collage_id, JobEvent.id > after)
             .order_by(JobEvent.id).limit(limit))
    return list(session.scalars(query))


def as_dict(row: JobEvent) -> dict[str, Any]:
    """The event as the client sees it: its payload with ``type``."""
    return {"type": row.type, **row.payload}
