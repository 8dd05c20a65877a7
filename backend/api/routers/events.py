"""``GET /collages/{id}/events``: the job's events as server-sent events.

Authorised once when the client subscribes (a short-lived session: an open
stream holds no database connection); then the process's :class:`EventHub`
delivers the job's events after the client's ``Last-Event-ID`` (header, or
``last_event_id`` query for clients that cannot set headers), so a reconnect
misses nothing. The stream ends after the job's terminal event; a comment line
every few seconds keeps proxies from closing an idle stream.
"""

from __future__ import annotations

import asyncio
import json
from collections.abc import AsyncIterator
from typing import Annotated

from fastapi import APIRouter, Depends, Header, Query, Request
from fastapi.responses import StreamingResponse
from starlette.concurrency import run_in_threadpool

from backend import events
from backend.api import urls
from backend.api.deps import MAX_INT, PlainText, bearer_scheme, principal_of, session_slot
from backend.api.schemas.errors import ERROR_RESPONSES
from backend.event_hub import EventHub
from backend.services import access
from backend.services.access import Action

router = APIRouter(tags=["collages"], responses=ERROR_RESPONSES,
                   dependencies=[PlainText])

KEEPALIVE_SECONDS = 10.0
#: Reconnection delay suggested to clients (ms).
RETRY_MS = 1000


def _event_types() -> str:
    """One Markdown item per event type of :mod:`backend.events`, with its payload."""
    lines = []
    for model in events.EVENT_TYPES:
        name = model.model_fields["type"].default
        fields = "; ".join(f"`{field}`: {(info.description or '').rstrip('.')}"
                           for field, info in model.model_fields.items() if field != "type")
        lines.append(f"- `{name}`: {(model.__doc__ or '').strip()}"
                     + (f" Payload: {fields}." if fields else ""))
    return "\n".join(lines)


STREAM_DESCRIPTION = f"""The job's events as server-sent events (`text/event-stream`), from the
first one (or after `Last-Event-ID`) until the job ends: `curl -N` or an `EventSource`.

Each event has an `id:` (send the last one you saw back as the `Last-Event-ID` header, or
the `last_event_id` query, to resume without missing one), an `event:` line naming its type
and a `data:` line holding a JSON object: `type` and the fields below. The stream ends after
`done`, `failed` or `cancelled`; a `: keep-alive` comment comes after {KEEPALIVE_SECONDS:g} s
without an event.
The job itself (`GET /collages/{{collage_id}}`) is the truth about its state.

{_event_types()}
"""


def format_event(row) -> str:
    data = json.dumps(urls.event_payload(row), separators=(",", ":"))
    return f"id: {row.id}\nevent: {row.type}\ndata: {data}\n\n"


async def _stream(hub: EventHub, collage_id: str, after: int) -> AsyncIterator[str]:
    yield f"retry: {RETRY_MS}\n\n"
    subscription = hub.subscribe(collage_id, after)
    try:  # a client that goes away cancels this generator (Starlette), which unsubscribes
        while True:
            try:
                row = await asyncio.wait_for(subscription.queue.get(), KEEPALIVE_SECONDS)
            except TimeoutError:
                yield ": keep-alive\n\n"
                continue
            yield format_event(row)
            if row.type in events.TERMINAL:
                return
    finally:
        hub.unsubscribe(subscription)


@router.get("/collages/{collage_id}/events", response_class=StreamingResponse,
            responses={200: {"content": {"text/event-stream": {}},
                             "description": "The event stream"}},
            summary="Follow the job's events", description=STREAM_DESCRIPTION,
            dependencies=[Depends(bearer_scheme)])
async def collage_events(
    collage_id: str,
    request: Request,
    last_event_id: Annotated[str | None, Header(alias="Last-Event-ID")] = None,
    since: Annotated[int | None, Query(alias="last_event_id", ge=0, le=MAX_INT)] = None,
) -> StreamingResponse:
    async with session_slot(request) as session:  # once, at subscribe; closed after
        await run_in_threadpool(
            lambda: access.collage(session, principal_of(request, session), collage_id,
                                   Action.READ))
    after = since or 0
    header = (last_event_id or "").strip()
    if header.isascii() and header.isdigit() and int(header) <= MAX_INT:  # else: not ours
        after = int(header)
    return StreamingResponse(_stream(request.app.state.event_hub, collage_id, after),
                             media_type="text/event-stream",
                             headers={"Cache-Control": "no-cache", "X-Accel-Buffering": "no"})
