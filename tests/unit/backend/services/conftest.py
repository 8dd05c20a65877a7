"""A migrated SQLite session for the service tests."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from sqlalchemy.orm import Session

from backend.db.migrate import upgrade
from backend.db.session import create_engine_for, session_factory


@pytest.fixture
def session(tmp_path: Path) -> Iterator[Session]:
    url = f"sqlite:///{tmp_path / 'db.sqlite'}"
    upgrade(url)
    engine = create_engine_for(url)
    with session_factory(engine)() as db:
        yield db
    engine.dispose()
