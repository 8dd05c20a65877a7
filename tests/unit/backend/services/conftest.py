"""A migrated SQLite session, local storage, settings and a SQLite broker for the
service tests."""

from __future__ import annotations

import base64
import json
import sqlite3
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from sqlalchemy.orm import Session

from backend.db.migrate import upgrade
from backend.db.session import create_engine_for, session_factory
from backend.queue import TaskQueue
from backend.settings import Settings
from backend.storage import LocalStorage


@pytest.fixture
def session(tmp_path: Path) -> Iterator[Session]:
    url = f"sqlite:///{tmp_path / 'db.sqlite'}"
    upgrade(url)
    engine = create_engine_for(url)
    with session_factory(engine)() as db:
        yield db
    engine.dispose()


@pytest.fixture
def settings(tmp_path: Path) -> Settings:
    return Settings(data_dir=tmp_path, sample_library=False)


@pytest.fixture
def storage(tmp_path: Path) -> LocalStorage:
    return LocalStorage(tmp_path / "objects")


@pytest.fixture
def queue(tmp_path: Path) -> Iterator[TaskQueue]:
    """A task queue on a SQLite broker of its own (read back with ``sent``)."""
    broker = tmp_path / "broker.db"
    queue = TaskQueue(Settings(data_dir=tmp_path, sample_library=False,
                               broker_url=f"sqla+sqlite:///{broker}"))
    yield queue
    queue.close()


@pytest.fixture
def sent(tmp_path: Path, queue: TaskQueue) -> Callable[[], list[tuple[str, str, list]]]:
    """``sent()``: every message on the broker so far as ``(queue, task name, args)``."""

    def read() -> list[tuple[str, str, list]]:
        broker = tmp_path / "broker.db"
        if not broker.exists():
            return []
        with sqlite3.connect(broker) as db:
            rows = db.execute("SELECT q.name, m.payload FROM kombu_message m JOIN kombu_queue q"
                              " ON q.id = m.queue_id ORDER BY m.id").fetchall()
        messages = []
        for name, payload in rows:
            message = json.loads(payload)
            args = json.loads(base64.b64decode(message["body"]))[0]
            messages.append((name, message["headers"]["task"], args))
        return messages

    return read


@pytest.fixture
def writer_waits(tmp_path: Path) -> Callable[[], bool]:
    """``writer_waits()``: whether another connection to the test database must wait to
    write (someone holds its write lock)."""

    def probe() -> bool:
        db = sqlite3.connect(tmp_path / "db.sqlite", timeout=0, isolation_level=None)
        try:
            db.execute("BEGIN IMMEDIATE")
        except sqlite3.OperationalError as exc:
            assert "locked" in str(exc)
            return True
        finally:
            db.close()  # rolls back the probe's own transaction
        return False

    return probe
