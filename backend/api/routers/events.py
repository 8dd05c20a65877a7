"""``GET /collages/{id}/events``: the job's events as server-sent events.

Authorised once when the client subscribes; then the ``job_events`` table is
tailed from the client's ``Last-Event-ID`` (header, or ``last_event_id`` query
for clients that cannot set headers), so a reconnect misses nothing. The
stream ends after the job's terminal event; a comment line every few seconds
keeps proxies from closing an idle stream.
"""

from __future__ import annotations

import asyncio
import json
import time
from collections.abc import AsyncIterator
from typing import Annotated

from fastapi import APIRouter, Header, Query, Request
from fastapi.responses import StreamingResponse
from starlette.concurrency import run_in_threadpool

from backend import events
from backend.api.deps import MAX_INT, CurrentUser, PlainText, SessionDep
from backend.api.schemas.errors import ERROR_RESPONSES
from backend.services import access
from backend.services.access import Action

router = APIRouter(tags=["collages"], responses=ERROR_RESPONSES,
                   dependencies=[PlainText])

POLL_SECONDS = 0.25
KEEPALIVE_SECONDS = 10.0
#: Reconnection delay suggested to clients (ms).
RETRY_MS = 1000


def format_event(row) -> str:
    data = json.dumps(events.as_dict(row), separators=(",", ":"))
    return f"id: {row.id}\nevent: {row.type}\ndata: {data}\n\n"


async def _stream(request: Request, collage_id: str, after: int) -> AsyncIterator[str]:
    sessions = request.app.state.sessions
    yield f"retry: {RETRY_MS}\n\n"
    last_sent = time.monotonic()

    def fetch(since: int):
        with sessions() as session:
            rows = events.read_after(session, collage_id, since)
            session.expunge_all()
            return rows

    while True:
        rows = await run_in_threadpool(fetch, after)
        for row in rows:
            yield format_event(row)
            after = row.id
            last_sent = time.monotonic()
            if row.type in events.TERMINAL:
                return
        if rows:
            continue
        if await request.is_disconnected():
            return
        if time.monotonic() - last_sent > KEEPALIVE_SECONDS:
            yield ": keep-alive\n\n"
            last_sent = time.monotonic()
        await asyncio.sleep(POLL_SECONDS)


@router.get("/collages/{collage_id}/events", response_class=StreamingResponse,
            responses={200: {"content": {"text/event-stream": {}}}})
def collage_events(
    collage_id: str,
    request: Request,
    session: SessionDep,
    me: CurrentUser,
    last_event_id: Annotated[str | None, Header(alias="Last-Event-ID")] = None,
    since: Annotated[int | None, Query(alias="last_event_id", ge=0, le=MAX_INT)] = None,
) -> StreamingResponse:
    access.collage(session, me, collage_id, Action.READ)  # authorised once, at subscribe
    after = since or 0
    header = (last_event_id or "").strip()
    if header.isascii() and header.isdigit() and int(header) <= MAX_INT:  # else: not ours
        after = int(header)
    return StreamingResponse(_stream(request, collage_id, after),
                             media_type="text/event-stream",
                             headers={"Cache-Control": "no-cache", "X-Accel-Buffering": "no"})
