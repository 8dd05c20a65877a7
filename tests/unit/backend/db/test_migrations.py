from __future__ import annotations

import sqlalchemy as sa
from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext
from alembic.script import ScriptDirectory

from backend.db.migrate import alembic_config, downgrade, upgrade
from backend.db.models import Base
from backend.db.session import create_engine_for

TABLES = {"libraries", "photos", "collages", "collage_passes", "job_events", "targets",
          "users", "auth_sessions", "api_tokens", "teams", "memberships", "invites",
          "library_shares", "login_failures", "audit_log",
          "print_jobs"}


def tables(url: str) -> set[str]:
    engine = create_engine_for(url)
    try:
        return set(sa.inspect(engine).get_table_names())
    finally:
        engine.dispose()


def test_upgrade_from_empty_creates_every_table_and_downgrade_removes_them(
    sqlite_url: str,
) -> None:
    upgrade(sqlite_url)
    assert tables(sqlite_url) == TABLES | {"alembic_version"}
    upgrade(sqlite_url)  # idempotent at head
    downgrade(sqlite_url)
    assert tables(sqlite_url) == {"alembic_version"}
    upgrade(sqlite_url)
    assert tables(sqlite_url) == TABLES | {"alembic_version"}


def test_the_database_is_at_the_single_head(engine: sa.Engine) -> None:
    heads = ScriptDirectory.from_config(alembic_config()).get_heads()
    assert len(heads) == 1
    with engine.connect() as connection:
        assert MigrationContext.configure(connection).get_current_heads() == tuple(heads)


def test_migrations_match_the_models(engine: sa.Engine) -> None:
    with engine.connect() as connection:
        context = MigrationContext.configure(
            connection,
            opts={"compare_type": True, "compare_server_default": True,
                  "target_metadata": Base.metadata},
        )
        assert compare_metadata(context, Base.metadata) == []


def test_migrated_sqlite_keeps_foreign_keys_on_and_uses_wal(engine: sa.Engine) -> None:
    with engine.connect() as connection:
        assert connection.exec_driver_sql("PRAGMA foreign_keys").scalar_one() == 1
        assert connection.exec_driver_sql("PRAGMA journal_mode").scalar_one() == "wal"
