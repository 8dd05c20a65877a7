"""Annotated dependencies: the request's database session, storage, queue, settings, and
the caller (:data:`CurrentUser`: a session cookie with its CSRF token, or a Bearer token)."""

from __future__ import annotations

import hmac
from collections.abc import Iterator
from typing import Annotated

from fastapi import Depends, Query, Request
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


def _session(request: Request) -> Iterator[Session]:
    with request.app.state.sessions() as session:
        yield session


def _storage(request: Request) -> Storage:
    return request.app.state.storage


def _queue(request: Request) -> TaskQueue:
    return request.app.state.queue


def _settings(request: Request) -> Settings:
    return request.app.state.settings


def _plain_text(request: Request) -> None:
    """No path or query parameter may hold a NUL character (PostgreSQL cannot store one,
    no id or name has one); request bodies are checked by their models' RequestModel."""
    for name, value in (*request.path_params.items(), *request.query_params.multi_items()):
        if isinstance(value, str) and "\x00" in value:
            raise InvalidInput(f"{name}: must not contain NUL characters", code="invalid",
                               details={"field": name})


SessionDep = Annotated[Session, Depends(_session)]
StorageDep = Annotated[Storage, Depends(_storage)]
QueueDep = Annotated[TaskQueue, Depends(_queue)]
SettingsDep = Annotated[Settings, Depends(_settings)]
#: In every router's ``dependencies``.
PlainText = Depends(_plain_text)
#: The ``offset`` query parameter of a paged list.
Offset = Annotated[int, Query(ge=0, le=MAX_INT, description="Items to skip.")]


def _principal(request: Request, session: SessionDep) -> Principal:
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


CurrentUser = Annotated[Principal, Depends(_principal)]
