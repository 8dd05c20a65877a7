from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from sqlalchemy.engine import Engine
from sqlalchemy.orm import Session

from backend.db.migrate import upgrade
from backend.db.session import create_engine_for, session_factory


@pytest.fixture
def sqlite_url(tmp_path: Path) -> str:
    return f"sqlite:///{tmp_path / 'data' / 'photocollage.db'}"


@pytest.fixture
def engine(sqlite_url: str) -> Iterator[Engine]:
    """A SQLite file migrated to head by ``backend.db.migrate.upgrade``."""
    upgrade(sqlite_url)
    engine = create_engine_for(sqlite_url)
    yield engine
    engine.dispose()


@pytest.fixture
def session(engine: Engine) -> Iterator[Session]:
    with session_factory(engine)() as session:
        yield session
