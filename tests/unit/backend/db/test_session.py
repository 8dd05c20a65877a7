from __future__ import annotations

import threading
from pathlib import Path

import sqlalchemy as sa

from backend.db.session import create_engine_for, is_sqlite, session_factory


def test_sqlite_connections_enforce_foreign_keys_and_use_wal(tmp_path: Path) -> None:
    engine = create_engine_for(f"sqlite:///{tmp_path / 'x.db'}")
    try:
        with engine.connect() as connection:
            assert connection.exec_driver_sql("PRAGMA foreign_keys").scalar_one() == 1
            assert connection.exec_driver_sql("PRAGMA journal_mode").scalar_one() == "wal"
    finally:
        engine.dispose()


def test_sqlite_connections_can_be_used_from_another_thread(tmp_path: Path) -> None:
    engine = create_engine_for(f"sqlite:///{tmp_path / 'x.db'}")
    results: list[object] = []
    with engine.connect() as connection:
        worker = threading.Thread(
            target=lambda: results.append(connection.execute(sa.text("select 7")).scalar())
        )
        worker.start()
        worker.join()
    engine.dispose()
    assert results == [7]


def test_in_memory_sqlite_is_one_database_for_all_sessions() -> None:
    engine = create_engine_for("sqlite://")
    make_session = session_factory(engine)
    with make_session() as session:
        session.execute(sa.text("create table t (v integer)"))
        session.execute(sa.text("insert into t values (3)"))
        session.commit()
    with make_session() as session:
        assert session.execute(sa.text("select v from t")).scalar_one() == 3
    engine.dispose()


def test_postgres_engine_pings_and_does_not_connect_on_creation() -> None:
    engine = create_engine_for("postgresql+psycopg://nobody@127.0.0.1:1/none")
    assert engine.pool._pre_ping
    assert not is_sqlite(engine.url)
    engine.dispose()


def test_keyword_arguments_win() -> None:
    engine = create_engine_for("postgresql+psycopg://nobody@127.0.0.1:1/none",
                               pool_pre_ping=False, pool_size=2)
    assert not engine.pool._pre_ping
    assert engine.pool.size() == 2
    engine.dispose()


def test_sessions_keep_objects_readable_after_commit(tmp_path: Path) -> None:
    factory = session_factory(create_engine_for(f"sqlite:///{tmp_path / 'x.db'}"))
    assert factory.kw["expire_on_commit"] is False
