"""The real services the later layers rely on answer, and round-trip data."""

from __future__ import annotations

import uuid

import sqlalchemy as sa


def test_redis_round_trip(redis_client) -> None:
    key = f"photocollage-test:{uuid.uuid4()}"
    redis_client.set(key, b"value", ex=30)
    assert redis_client.get(key) == b"value"


def test_postgres_round_trip(database_url: str) -> None:
    engine = sa.create_engine(database_url)
    table = f"photocollage_probe_{uuid.uuid4().hex[:8]}"
    try:
        with engine.begin() as connection:
            connection.execute(sa.text(f"create temporary table {table} (v integer)"))
            connection.execute(sa.text(f"insert into {table} values (41), (1)"))
            total = connection.execute(sa.text(f"select sum(v) from {table}")).scalar_one()
        assert total == 42
    finally:
        engine.dispose()
