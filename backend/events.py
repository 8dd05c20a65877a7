"""Job events: one discriminated union of payloads, persisted in ``job_events``.

The table is the transport: a worker appends rows, an SSE stream tails them by
id (``WHERE collage_id = ? AND id > ?``), so a reconnecting client with
``Last-Event-ID`` misses nothing, in the embedded default (no Redis) as well as
scaled out. The job row, not this stream, is the truth about the job's state.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal, get_args

import sqlalchemy as sa
from pydantic import BaseModel, Field, TypeAdapter
from sqlalchemy.orm import Session

from backend.db.models import JobEvent


class _Event(BaseModel):
    model_config = {"extra": "forbid"}


#: Any event's payload (what :func:`publish` takes).
JobPayload = _Event


class _Progressing(_Event):
    """An event of a running job: its progress and the time it still needs."""

    percent: float = Field(description="Overall progress of the job, 0-100.")
    eta_seconds: float | None = Field(None, description="About how many seconds the job "
                                      "still needs, from the stage times measured so far "
                                      "(and recent collages'); null until it can tell.")


class StateEvent(_Event):
    """The job changed state."""

    type: Literal["state"] = "state"
    state: str = Field(description="``queued`` or ``running``.")
    attempt: int = Field(0, description="0 while queued; then the attempt running it (1, "
                         "more once a lost worker's job is taken over).")


class StageEvent(_Progressing):
    """A stage of the job started."""

    type: Literal["stage"] = "stage"
    stage: str = Field(description="``indexing`` (waiting for the library's photos), "
                       "``features``, ``tiling``, ``matching``, ``compositing``, "
                       "``postprocess`` or ``metrics``.")
    level: int | None = Field(None, description="The pass it belongs to (0-based), if any.")


class ProgressEvent(_Progressing):
    """Progress within a stage (the tiles matched so far)."""

    type: Literal["progress"] = "progress"
    stage: str = Field(description="The stage, e.g. ``matching``.")
    level: int | None = Field(None, description="The pass (0-based), if any.")
    done: int = Field(description="Items done so far.")
    total: int = Field(description="Items in the stage.")


class PassRecord(BaseModel):
    """What a pass is, as its row keeps it, the plan lists it and its event and the API
    show it: its level, tile counts and metrics (``tiles``, ``refined`` and ``next_active``
    are missing from passes of old releases)."""

    level: int
    tiles: int | None = None
    refined: int | None = None
    next_active: int | None = None
    metrics: dict[str, Any] = Field(default_factory=dict)


class PassEvent(_Progressing):
    """A pass is finished and its images can be fetched."""

    type: Literal["pass"] = "pass"
    level: int = Field(description="The pass (0-based).")
    levels: int = Field(description="Passes planned.")
    tiles: int = Field(description="Tiles in this pass.")
    refined: int = Field(description="Tiles this pass matched (the active ones).")
    next_active: int = Field(description="Tiles the next pass will refine.")
    metrics: dict[str, Any] = Field(description="How close the pass is to the target: "
                                    "``psnr_y`` and ``ssim_y`` by blur (a share of the long "
                                    "side), ``ciede2000_2pct`` (colour difference).")
    urls: dict[str, str] = Field(default_factory=dict, description="PNG URLs: ``collage``, "
                                 "``error`` (its error map) and, but after the last pass, "
                                 "``tiles`` (the tiles the next pass refines, outlined).")


class DoneEvent(_Event):
    """The collage succeeded (the stream ends)."""

    type: Literal["done"] = "done"
    urls: dict[str, str] = Field(default_factory=dict, description="``result`` (PNG), "
                                 "``plan`` (JSON), ``job``, ``animation`` (GIF of the "
                                 "passes), ``passes_zip`` (every pass and its error map, then "
                                 "the result, in a zip).")
    metrics: dict[str, Any] = Field(description="The collage's measures: ``accuracy`` (as "
                                    "in a pass) and ``accuracy_uncorrected``, ``tiles`` "
                                    "(counts, sizes, photos used), ``detail_retention``.")


class FailedEvent(_Event):
    """The job failed (the stream ends)."""

    type: Literal["failed"] = "failed"
    reason: str = Field(description="Why, in words a person can act on.")


class CancelledEvent(_Event):
    """The job was cancelled (the stream ends)."""

    type: Literal["cancelled"] = "cancelled"


Event = Annotated[
    StateEvent | StageEvent | ProgressEvent | PassEvent | DoneEvent | FailedEvent
    | CancelledEvent,
    Field(discriminator="type"),
]
EVENT_ADAPTER: TypeAdapter[Event] = TypeAdapter(Event)
#: Every event model of the union, in its order (the API's description of the stream).
EVENT_TYPES: tuple[type[_Event], ...] = get_args(get_args(Event)[0])
#: After one of these, a stream ends.
TERMINAL = frozenset({"done", "failed", "cancelled"})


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
