"""The migrations and model round-trips on the real PostgreSQL, in a throwaway schema."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
import sqlalchemy as sa
from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext
from sqlalchemy.orm import Session

from backend.db.migrate import downgrade, upgrade
from backend.db.models import Base
from backend.db.session import create_engine_for, session_factory
from tests.integration.conftest import throwaway_schema
from tests.unit.backend.db.roundtrip import (
    check_cascading_delete,
    check_constraints,
    check_full_round_trip,
)
from tests.unit.backend.db.test_migrations import TABLES

pytestmark = pytest.mark.postgres



@pytest.fixture(scope="module")
def schema_url(database_url: str) -> Iterator[str]:
    """A URL whose connections use a fresh schema ``pc_test_<random>`` (dropped afterwards)."""
    with throwaway_schema(database_url) as url:
        yield url


@pytest.fixture(scope="module")
def migrated(schema_url: str) -> Iterator[sa.Engine]:
    upgrade(schema_url)
    engine = create_engine_for(schema_url)
    yield engine
    engine.dispose()


@pytest.fixture
def session(migrated: sa.Engine) -> Iterator[Session]:
    with session_factory(migrated)() as session:
        yield session
        session.rollback()
        for table in reversed(Base.metadata.sorted_tables):
            session.execute(table.delete())
        session.commit()


def test_migrations_land_in_the_throwaway_schema(migrated: sa.Engine) -> None:
    with migrated.connect() as connection:
        schema = connection.execute(sa.text("select current_schema()")).scalar_one()
    assert schema.startswith("pc_test_")
    assert set(sa.inspect(migrated).get_table_names(schema=schema)) == TABLES | {"alembic_version"}


def test_migrations_match_the_models(migrated: sa.Engine) -> None:
    with migrated.connect() as connection:
        context = MigrationContext.configure(
            connection,
            opts={"compare_type": True, "compare_server_default": True,
                  "target_metadata": Base.metadata},
        )
        assert compare_metadata(context, Base.metadata) == []


def test_models_round_trip(session: Session) -> None:
    check_full_round_trip(session)


def test_constraints_are_enforced(session: Session) -> None:
    check_constraints(session)


def test_deleting_a_library_cascades_in_the_database(session: Session) -> None:
    check_cascading_delete(session)


def test_downgrade_and_upgrade_again(migrated: sa.Engine, schema_url: str) -> None:
    migrated.dispose()
    downgrade(schema_url)
    assert set(sa.inspect(migrated).get_table_names()) == {"alembic_version"}
    upgrade(schema_url)
    assert set(sa.inspect(migrated).get_table_names()) == TABLES | {"alembic_version"}


def test_the_consent_revision_backfills_collage_teams_and_keeps_old_shares(
        database_url: str) -> None:
    from tests.unit.backend.db.test_migrations import check_consent_backfill

    with throwaway_schema(database_url) as url:
        check_consent_backfill(url)
