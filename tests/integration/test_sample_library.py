"""First start: ``create_sample_library`` on a fresh data directory makes "Sample photos"
from the shipped sample (worker/sample) with every photo, and the sample targets."""

from __future__ import annotations

from pathlib import Path

import sqlalchemy as sa

from backend.db.migrate import upgrade
from backend.db.models import Library, Photo, Target
from backend.db.session import create_engine_for, session_factory
from backend.settings import Settings
from worker import sample
from worker.cli import SAMPLE_LIBRARY, create_sample_library


def fresh_settings(tmp_path: Path, **overrides) -> Settings:
    url = f"sqlite:///{tmp_path / 'db.sqlite'}"
    upgrade(url)
    return Settings(data_dir=tmp_path / "data", database_url=url,
                    broker_url=f"sqla+sqlite:///{tmp_path / 'broker.db'}", **overrides)


def test_a_fresh_install_gets_the_whole_sample_once(tmp_path: Path) -> None:
    settings = fresh_settings(tmp_path)
    library_id = create_sample_library(settings)
    assert library_id
    engine = create_engine_for(settings.resolved_database_url)
    try:
        with session_factory(engine)() as session:
            library = session.get(Library, library_id)
            assert library.name == SAMPLE_LIBRARY and library.owner_id is None  # adopted later
            names = set(session.scalars(sa.select(Photo.original_name)
                                        .where(Photo.library_id == library_id)))
            assert names == {entry.name for entry in sample.photos()}
            assert library.photo_count == len(sample.photos())
            newest_first = list(session.scalars(
                sa.select(Target.name).order_by(Target.created_at.desc(), Target.id)))
        # the web page preselects the newest target while all are the sample's
        assert newest_first == [sample.target_name(entry) for entry in sample.targets()]
        assert newest_first[0] == "Sample: flower"
        assert create_sample_library(settings) is None  # not twice
    finally:
        engine.dispose()


def test_no_sample_when_switched_off(tmp_path: Path) -> None:
    assert create_sample_library(fresh_settings(tmp_path, sample_library=False)) is None
