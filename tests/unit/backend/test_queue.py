"""backend.queue on the embedded default's SQLite broker (kombu's SQLAlchemy transport)."""

from __future__ import annotations

import sqlite3
from pathlib import Path

from backend.queue import ALL_QUEUES, INDEX_LIBRARY, TaskQueue
from backend.settings import Settings
from worker.cli import _migrate


def _settings(tmp_path: Path) -> Settings:
    return Settings(data_dir=tmp_path / "data", database_url=f"sqlite:///{tmp_path / 'db.sqlite'}",
                    broker_url=f"sqla+sqlite:///{tmp_path / 'broker.db'}", sample_library=False)


def _queues(tmp_path: Path) -> list[str]:
    with sqlite3.connect(tmp_path / "broker.db") as broker:
        return [row[0] for row in broker.execute("select name from kombu_queue order by name")]


def test_migrate_makes_every_queue_before_an_api_or_a_worker_uses_one(tmp_path: Path) -> None:
    # made on first use instead, an API's first send and a starting worker's declaration
    # collided on the row's unique name (a 500 on a fresh install's first upload)
    settings = _settings(tmp_path)
    _migrate(settings)
    assert _queues(tmp_path) == sorted(ALL_QUEUES)
    _migrate(settings)  # a second start finds them: one row each
    queue = TaskQueue(settings)
    try:
        queue.declare()
        queue.send(INDEX_LIBRARY, ["some-library"])
    finally:
        queue.close()
    assert _queues(tmp_path) == sorted(ALL_QUEUES)
    with sqlite3.connect(tmp_path / "broker.db") as broker:
        assert broker.execute("select count(*) from kombu_message").fetchone() == (1,)
