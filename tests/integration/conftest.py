"""Real services for integration tests: Redis and PostgreSQL.

``PHOTOCOLLAGE_TEST_REDIS_URL`` (default ``redis://127.0.0.1:6379/15``) and
``PHOTOCOLLAGE_TEST_DATABASE_URL`` (default PostgreSQL database ``test`` on
127.0.0.1) name them. Where one does not answer, its tests are skipped with the
reason, except under ``CI=true``, where a missing service fails the run.
"""

from __future__ import annotations

import contextlib
import os
import uuid
from collections.abc import Iterator

import pytest

REDIS_URL = os.environ.get("PHOTOCOLLAGE_TEST_REDIS_URL", "redis://127.0.0.1:6379/15")
DATABASE_URL = os.environ.get(
    "PHOTOCOLLAGE_TEST_DATABASE_URL", "postgresql+psycopg://postgres@127.0.0.1:5432/test"
)


def _unavailable(what: str, url: str, error: Exception) -> None:
    reason = f"{what} at {url} does not answer ({type(error).__name__}: {error})"
    if os.environ.get("CI", "").lower() == "true":
        pytest.fail(f"{reason}; under CI=true a missing service is a failure", pytrace=False)
    pytest.skip(reason)


@pytest.fixture(scope="session")
def redis_url() -> str:
    import redis

    client = redis.Redis.from_url(REDIS_URL, socket_connect_timeout=2)
    try:
        client.ping()
    except redis.RedisError as error:
        _unavailable("Redis", REDIS_URL, error)
    finally:
        client.close()
    return REDIS_URL


@pytest.fixture(scope="session")
def database_url() -> str:
    import sqlalchemy as sa

    engine = sa.create_engine(DATABASE_URL, connect_args={"connect_timeout": 3})
    try:
        with engine.connect() as connection:
            connection.execute(sa.text("select 1"))
    except sa.exc.SQLAlchemyError as error:
        _unavailable("PostgreSQL", DATABASE_URL, error)
    finally:
        engine.dispose()
    return DATABASE_URL


@pytest.fixture
def redis_client(redis_url: str) -> Iterator[object]:
    import redis

    client = redis.Redis.from_url(redis_url)
    client.flushdb()
    yield client
    client.flushdb()
    client.close()


@contextlib.contextmanager
def throwaway_schema(database_url: str) -> Iterator[str]:
    """A URL whose connections use a fresh schema ``pc_test_<random>`` (dropped afterwards)."""
    import sqlalchemy as sa
    from sqlalchemy.engine import make_url

    schema = f"pc_test_{uuid.uuid4().hex[:12]}"
    admin = sa.create_engine(database_url)
    with admin.begin() as connection:
        connection.execute(sa.text(f'CREATE SCHEMA "{schema}"'))
    url = make_url(database_url).update_query_dict({"options": f"-csearch_path={schema}"})
    try:
        yield url.render_as_string(hide_password=False)
    finally:
        with admin.begin() as connection:
            connection.execute(sa.text(f'DROP SCHEMA IF EXISTS "{schema}" CASCADE'))
        admin.dispose()


@pytest.fixture
def pg_schema_url(database_url: str) -> Iterator[str]:
    with throwaway_schema(database_url) as url:
        yield url
