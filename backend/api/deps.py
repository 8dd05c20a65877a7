"""Annotated dependencies: the request's database session, storage, queue, settings, and
the caller (:data:`CurrentUser`: a session cookie with its CSRF token, or a Bearer token)."""

from __future__ import annotations

import hmac
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Annotated

import anyio.to_thread
from fastapi import Depends, Query, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from sqlalchemy.orm import Session

from backend.queue import TaskQueue
from backend.services import auth
from backend.services.access import Principal
from backend.services.errors import Forbidden, InvalidInput, NotAuthenticated
from backend.settings import Settings
from backend.storage import Storage

SESSION_COOKIE = "pc_session"
CSRF_HEADER = "X-CSRF-Token"
SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})
#: Largest offset or id a query may name: every database's integer columns hold it.
MAX_INT = 2**31 - 1


@asynccontextmanager
async def session_slot(request: Request) -> AsyncIterator[Session]:
    """A database session for this request, once one of ``app.state.session_slots``
    is free.

    Waiting for a slot takes no thread, and there are fewer slots than threads and
    than pooled connections (see :func:`backend.main.create_app`), so a request that
    has a session always gets its connection and its threads: without the slots a
    burst of requests holds every connection while waiting for threads held by
    requests that wait for a connection (a deadlock seen under load). The session
    connects lazily and is closed on threads of its own (``app.state.closers``).
    """
    slots = request.app.state.session_slots
    await slots.acquire()
    session = request.app.state.sessions()
    try:
        yield session
    finally:
        try:
            await anyio.to_thread.run_sync(session.close, limiter=request.app.state.closers)
        finally:
            slots.release()


async def _session(request: Request) -> AsyncIterator[Session]:
    async with session_slot(request) as session:
        yield session


async def _storage(request: Request) -> Storage:
    return request.app.state.storage


async def _queue(request: Request) -> TaskQueue:
    return request.app.state.queue


async def _settings(request: Request) -> Settings:
    return request.app.state.settings


async def _plain_text(request: Request) -> None:
    """No path or query parameter may hold a NUL character (PostgreSQL cannot store one,
    no id or name has one); request bodies are checked by their models' RequestModel.
    (This and the other trivial dependencies are ``async``: they run on the event loop,
    not on a thread of their own per request.)"""
    for name, value in (*request.path_params.items(), *request.query_params.multi_items()):
        if isinstance(value, str) and "\x00" in value:
            raise InvalidInput(f"{name}: must not contain NUL characters", code="invalid",
                               details={"field": name})


#: Closed when the route function returns, before the response is sent: a request
#: holds a database connection only while its code runs (an event stream or a slow
#: client holds none), so connections never wait for threads that wait for them.
SessionDep = Annotated[Session, Depends(_session, scope="function")]
StorageDep = Annotated[Storage, Depends(_storage)]
QueueDep = Annotated[TaskQueue, Depends(_queue)]
SettingsDep = Annotated[Settings, Depends(_settings)]
#: In every router's ``dependencies``.
PlainText = Depends(_plain_text)
#: The ``offset`` query parameter of a paged list.
Offset = Annotated[int, Query(ge=0, le=MAX_INT, description="Items to skip.")]


#: The OpenAPI security scheme of API tokens (Swagger UI's Authorize button), on every
#: operation that depends on :func:`principal_of`. It only documents: it never refuses a
#: request (``auto_error=False``) and :func:`principal_of` reads the header itself.
bearer_scheme = HTTPBearer(
    scheme_name="APIToken", bearerFormat="pct_...", auto_error=False,
    description="An API token (`POST /tokens`, or the web UI's API tokens page), sent as "
                "`Authorization: Bearer pct_...`. The web UI's session cookie works too "
                "(with its `X-CSRF-Token` header on writes).")
BearerDoc = Annotated[HTTPAuthorizationCredentials | None, Depends(bearer_scheme)]


def principal_of(request: Request, session: SessionDep,
                 _documented: BearerDoc = None) -> Principal:
    """Who is asking: a Bearer token, or the session cookie (with CSRF on writes)."""
    header = request.headers.get("authorization", "")
    if header.lower().startswith("bearer "):
        principal = auth.from_token(session, header[7:].strip())
        if principal is None:
            raise NotAuthenticated("the API token is invalid, revoked or expired",
                                   code="invalid_token")
    else:
        secret = request.cookies.get(SESSION_COOKIE)
        principal = auth.from_session(session, secret) if secret else None
        if principal is None:
            raise NotAuthenticated("sign in first (or send an API token as "
                                   "'Authorization: Bearer ...')")
        if request.method not in SAFE_METHODS:
            sent = request.headers.get(CSRF_HEADER, "")
            if not hmac.compare_digest(sent.encode(), (principal.csrf_token or "").encode()):
                raise Forbidden(f"missing or wrong {CSRF_HEADER} header", code="csrf_failed")
    if principal.read_only and request.method not in SAFE_METHODS:
        raise Forbidden("this API token is read-only", code="read_only_token")
    return principal


CurrentUser = Annotated[Principal, Depends(principal_of)]
