"""The FastAPI app factory: ``uvicorn --factory backend.main:create_app``.

Resources are created in the lifespan, not at import: the database engine and
session factory, the storage, the task queue client. The static front-end in
``frontend/`` is mounted at ``/`` after the API routes.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from pathlib import Path

import anyio
import anyio.to_thread
from fastapi import FastAPI
from fastapi.staticfiles import StaticFiles
from starlette.datastructures import Headers
from starlette.types import ASGIApp, Receive, Scope, Send

from backend.api import errors
from backend.api.headers import SecurityHeaders
from backend.api.routers import (
    accounts,
    collages,
    docs,
    downloads,
    events,
    health,
    libraries,
    teams,
)
from backend.db.session import create_engine_for, session_factory
from backend.event_hub import EventHub
from backend.queue import TaskQueue
from backend.settings import Settings, get_settings
from backend.storage import LocalStorage

log = logging.getLogger(__name__)

FRONTEND = Path(__file__).resolve().parent.parent / "frontend"


async def _reconcile_forever(app: FastAPI, settings: Settings) -> None:
    """Every ``reconcile_seconds``: re-send the tasks of jobs no worker holds."""
    from datetime import timedelta

    from starlette.concurrency import run_in_threadpool

    from backend.services import job_lease

    def once() -> list[str]:
        with app.state.sessions() as session:
            return job_lease.reconcile(
                session, app.state.queue,
                lease=timedelta(seconds=settings.job_lease_seconds),
                requeue_after=timedelta(seconds=settings.requeue_after_seconds))

    while True:
        await asyncio.sleep(settings.reconcile_seconds)
        try:
            sent = await run_in_threadpool(once)
            if sent:
                log.warning("re-sent the tasks of %d job(s) no worker held", len(sent))
        except Exception:  # the database or broker is down: try again next time
            log.exception("reconciling jobs failed")


class BodyLimit:
    """413 before reading a body whose Content-Length is over ``max_upload_bytes``
    (plain ASGI: it does not wrap every response in a stream, as ``@app.middleware``
    would, so event streams and files pass through untouched)."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] == "http":
            length = Headers(scope=scope).get("content-length", "")
            limit = scope["app"].state.settings.max_upload_bytes
            if length.isdigit() and int(length) > limit:
                response = errors.error_response(
                    413, "too_large", f"the request is larger than {limit:,} bytes")
                await response(scope, receive, send)
                return
        await self.app(scope, receive, send)


class _App(FastAPI):
    """FastAPI whose every answer carries the security headers: :class:`SecurityHeaders`
    wraps the whole stack, so even the plain 500 of Starlette's outermost
    ``ServerErrorMiddleware`` gets them (``add_middleware`` would sit inside it)."""

    def build_middleware_stack(self) -> ASGIApp:
        return SecurityHeaders(super().build_middleware_stack())


def limit_threads(app: FastAPI, config: Settings) -> int:
    """At startup (the lifespan), in the running event loop: sync routes run on
    ``api_threads`` threads (anyio's default limiter, the loop's own); at most
    ``api_threads - 4`` requests hold a database session at once
    (:func:`backend.api.deps.session_slot`); the pool has a connection for every thread
    (the event hub and the reconciler use the rest). Returns the thread count."""
    threads = config.api_threads
    anyio.to_thread.current_default_thread_limiter().total_tokens = threads
    app.state.session_slots = anyio.Semaphore(threads - 4)
    app.state.closers = anyio.CapacityLimiter(4)  # request sessions close on these
    return threads


def create_app(settings: Settings | None = None) -> FastAPI:
    """The API for ``settings`` (default: from the environment)."""

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        config = settings or get_settings()
        threads = limit_threads(app, config)
        engine = create_engine_for(config.resolved_database_url, threads=threads + 4)
        app.state.settings = config
        app.state.engine = engine
        app.state.sessions = session_factory(engine)
        app.state.storage = LocalStorage(config.storage_dir)
        app.state.queue = TaskQueue(config)
        app.state.event_hub = EventHub(app.state.sessions)
        reconciler = (asyncio.create_task(_reconcile_forever(app, config))
                      if config.reconcile_seconds > 0 else None)
        try:
            yield
        finally:
            if reconciler is not None:
                reconciler.cancel()
            await app.state.event_hub.close()
            app.state.queue.close()
            engine.dispose()

    # /docs and /redoc are ours (backend.api.routers.docs): offline, no inline script
    app = _App(title="Photocollage", version="0.1.0", lifespan=lifespan,
               docs_url=None, redoc_url=None,
               description="Photocollages from a target image and a library of photos.")
    errors.install(app)

    app.add_middleware(BodyLimit)

    for module in (health, accounts, teams, libraries, collages, downloads, events, docs):
        app.include_router(module.router)
    if FRONTEND.is_dir():
        app.mount("/", StaticFiles(directory=FRONTEND, html=True), name="frontend")
    return app
