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

from fastapi import FastAPI, Request
from fastapi.staticfiles import StaticFiles

from backend.api import errors
from backend.api.routers import accounts, collages, events, health, libraries, teams
from backend.db.session import create_engine_for, session_factory
from backend.queue import TaskQueue
from backend.settings import Settings, get_settings
from backend.storage import LocalStorage

log = logging.getLogger(__name__)

FRONTEND = Path(__file__).resolve().parent.parent / "frontend"


async def _reconcile_forever(app: FastAPI, settings: Settings) -> None:
    """Every ``reconcile_seconds``: re-send the tasks of jobs no worker holds."""
    from datetime import timedelta

    from starlette.concurrency import run_in_threadpool

    from backend.services import jobs

    def once() -> list[str]:
        with app.state.sessions() as session:
            return jobs.reconcile(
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


def create_app(settings: Settings | None = None) -> FastAPI:
    """The API for ``settings`` (default: from the environment)."""

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        config = settings or get_settings()
        engine = create_engine_for(config.resolved_database_url)
        app.state.settings = config
        app.state.engine = engine
        app.state.sessions = session_factory(engine)
        app.state.storage = LocalStorage(config.storage_dir)
        app.state.queue = TaskQueue(config)
        reconciler = (asyncio.create_task(_reconcile_forever(app, config))
                      if config.reconcile_seconds > 0 else None)
        try:
            yield
        finally:
            if reconciler is not None:
                reconciler.cancel()
            app.state.queue.close()
            engine.dispose()

    app = FastAPI(title="Photocollage", version="0.1.0", lifespan=lifespan,
                  description="Photocollages from a target image and a library of photos.")
    errors.install(app)

    @app.middleware("http")
    async def limit_body(request: Request, call_next):
        length = request.headers.get("content-length")
        limit = request.app.state.settings.max_upload_bytes
        if length and length.isdigit() and int(length) > limit:
            return errors.error_response(413, "too_large",
                                         f"the request is larger than {limit:,} bytes")
        return await call_next(request)

    for module in (health, accounts, teams, libraries, collages, events):
        app.include_router(module.router)
    if FRONTEND.is_dir():
        app.mount("/", StaticFiles(directory=FRONTEND, html=True), name="frontend")
    return app
