"""What a worker process has, on a real migrated SQLite database, storage and broker."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from backend.db.migrate import upgrade
from backend.db.session import create_engine_for, session_factory
from backend.queue import TaskQueue
from backend.settings import Settings
from backend.storage import LocalStorage
from worker.context import WorkerContext


@pytest.fixture
def context(tmp_path: Path) -> Iterator[WorkerContext]:
    settings = Settings(data_dir=tmp_path / "data", sample_library=False,
                        database_url=f"sqlite:///{tmp_path / 'db.sqlite'}",
                        broker_url=f"sqla+sqlite:///{tmp_path / 'broker.db'}")
    upgrade(settings.resolved_database_url)
    engine = create_engine_for(settings.resolved_database_url)
    queue = TaskQueue(settings)
    yield WorkerContext(settings, session_factory(engine), LocalStorage(settings.storage_dir),
                        queue)
    queue.close()
    engine.dispose()
