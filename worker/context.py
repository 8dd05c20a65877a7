"""Per-process resources of a worker: settings, database sessions, storage.

Created on first use in each worker process (after the fork), never at import.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

from sqlalchemy.orm import Session, sessionmaker

from backend.db.session import create_engine_for, session_factory
from backend.queue import TaskQueue
from backend.settings import Settings, get_settings
from backend.storage import LocalStorage


@dataclass
class WorkerContext:
    settings: Settings
    sessions: sessionmaker[Session]
    storage: LocalStorage
    queue: TaskQueue


@cache
def context() -> WorkerContext:
    """The worker process's context, from the environment's settings."""
    return context_for(get_settings())


def context_for(settings: Settings) -> WorkerContext:
    """A context of ``settings`` (a command's, e.g. ``photocollage check --data-dir``)."""
    engine = create_engine_for(settings.resolved_database_url)
    return WorkerContext(settings, session_factory(engine), LocalStorage(settings.storage_dir),
                         TaskQueue(settings))
