"""One poller per API process for every open event stream.

Each SSE client subscribes with its job id and the last event id it has; the hub
reads the new events of all subscribed jobs in ONE query per tick (a
short-lived session, its connection back in the pool at once) and hands each
subscriber the rows after its own cursor. A hundred open streams thus cost a few
queries a second, not hundreds, and hold no database connection while they wait.

Events of one job are written by one party at a time (the worker holding it, or
the API cancelling a queued job), so within a job ids become visible in order and
a per-subscriber cursor misses nothing.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from collections.abc import Callable
from dataclasses import dataclass, field

import anyio.to_thread
import sqlalchemy as sa
from sqlalchemy.orm import Session

from backend.db.models import JobEvent

log = logging.getLogger(__name__)

#: Seconds between two reads of new events.
POLL_SECONDS = 0.25
#: Rows read per tick at most (a subscriber behind by more gets the rest next tick).
BATCH = 2000


@dataclass(eq=False)
class Subscription:
    """One open stream: the rows for it arrive on ``queue`` in id order."""

    collage_id: str
    after: int
    queue: asyncio.Queue[JobEvent] = field(default_factory=asyncio.Queue)


class EventHub:
    """Subscriptions by job, and the task that polls for all of them."""

    def __init__(self, sessions: Callable[[], Session], *, poll: float = POLL_SECONDS) -> None:
        self._sessions = sessions
        self._poll = poll
        self._subscriptions: set[Subscription] = set()
        self._task: asyncio.Task[None] | None = None
        self._wake = asyncio.Event()

    def subscribe(self, collage_id: str, after: int) -> Subscription:
        subscription = Subscription(collage_id, after)
        self._subscriptions.add(subscription)
        if self._task is None or self._task.done():
            self._task = asyncio.get_running_loop().create_task(self._run())
        self._wake.set()  # the backlog at once, not after a tick
        return subscription

    def unsubscribe(self, subscription: Subscription) -> None:
        self._subscriptions.discard(subscription)

    @property
    def streams(self) -> int:
        return len(self._subscriptions)

    async def close(self) -> None:
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task

    async def _run(self) -> None:
        while True:
            if self._subscriptions:
                try:
                    await self._tick()
                except Exception:  # the database is away: streams wait, try next tick
                    log.warning("reading job events failed", exc_info=True)
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._wake.wait(), self._poll)
            self._wake.clear()

    async def _tick(self) -> None:
        cursors: dict[str, int] = {}
        for sub in self._subscriptions:
            cursors[sub.collage_id] = min(sub.after, cursors.get(sub.collage_id, sub.after))
        rows = await anyio.to_thread.run_sync(self._read, cursors)
        for sub in list(self._subscriptions):
            for row in rows:
                if row.collage_id == sub.collage_id and row.id > sub.after:
                    sub.queue.put_nowait(row)
                    sub.after = row.id

    def _read(self, cursors: dict[str, int]) -> list[JobEvent]:
        """The events after each job's cursor, in id order (one query)."""
        wanted = sa.or_(*(sa.and_(JobEvent.collage_id == collage_id, JobEvent.id > after)
                          for collage_id, after in cursors.items()))
        with self._sessions() as session:
            rows = list(session.scalars(
                sa.select(JobEvent).where(wanted).order_by(JobEvent.id).limit(BATCH)))
            session.expunge_all()
        return rows
