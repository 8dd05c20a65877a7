"""Engine and session factories. Nothing here runs at import time.

``create_engine_for(url)`` configures the engine for its backend:

- SQLite: usable from the API's threads (``check_same_thread=False``), every
  connection switched to WAL (readers do not block the writer), foreign keys
  enforced (SQLite ignores them by default) and a busy timeout; in-memory
  databases share one connection so that every session sees the same tables.
- PostgreSQL (and anything else): ``pool_pre_ping`` so that connections dropped
  by a database restart are replaced instead of failing a request.
"""

from __future__ import annotations

from typing import Any

import sqlalchemy as sa
from sqlalchemy.engine import Engine, make_url
from sqlalchemy.orm import Session, sessionmaker
from sqlalchemy.pool import StaticPool

#: Seconds a SQLite connection waits for another writer before "database is locked".
SQLITE_BUSY_TIMEOUT = 30


def is_sqlite(url: str | sa.URL) -> bool:
    return make_url(url).get_backend_name() == "sqlite"


def _is_memory(url: sa.URL) -> bool:
    return url.database in (None, "", ":memory:") or url.query.get("mode") == "memory"


def _sqlite_on_connect(dbapi_connection: Any, _connection_record: Any) -> None:
    cursor = dbapi_connection.cursor()
    try:
        cursor.execute("PRAGMA foreign_keys=ON")
        cursor.execute("PRAGMA journal_mode=WAL")
        cursor.execute("PRAGMA synchronous=NORMAL")
    finally:
        cursor.close()


def create_engine_for(url: str | sa.URL, *, threads: int | None = None,
                      **kwargs: Any) -> Engine:
    """An engine for ``url`` set up for its backend (see the module docstring).

    ``threads``: how many threads may use it at once (the API's thread pool); the
    pool then has a connection for each, so a thread never waits for a connection
    held by a request that waits for a thread, and a checkout that still waits
    gives up after 10 s (``sqlalchemy.exc.TimeoutError``: a 503) instead of 30.
    Extra keyword arguments go to :func:`sqlalchemy.create_engine` and win over
    the defaults chosen here. Creating the engine does not connect.
    """
    url = make_url(url)
    if threads is not None and not _is_memory(url):
        kwargs = {"pool_size": min(threads, 10), "max_overflow": max(threads - 10, 0),
                  "pool_timeout": 10} | kwargs
    if url.get_backend_name() == "sqlite":
        connect_args = {"check_same_thread": False, "timeout": SQLITE_BUSY_TIMEOUT}
        connect_args.update(kwargs.pop("connect_args", {}))
        options: dict[str, Any] = {"connect_args": connect_args}
        if _is_memory(url):
            options["poolclass"] = StaticPool
        engine = sa.create_engine(url, **(options | kwargs))
        sa.event.listen(engine, "connect", _sqlite_on_connect)
        return engine
    return sa.create_engine(url, **({"pool_pre_ping": True} | kwargs))


def session_factory(engine: Engine) -> sessionmaker[Session]:
    """Sessions bound to ``engine``; objects stay readable after commit."""
    return sessionmaker(bind=engine, expire_on_commit=False, autoflush=False)
