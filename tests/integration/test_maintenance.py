"""`photocollage check` and `photocollage reindex` on a real data directory."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import sqlalchemy as sa
from fastapi.testclient import TestClient

from backend.db.migrate import upgrade
from backend.db.models import Photo, PhotoState
from backend.db.session import create_engine_for, session_factory
from backend.main import create_app
from backend.queue import TaskQueue
from backend.settings import Settings
from backend.storage import LocalStorage
from tests.integration.api.conftest import as_token, jpeg_bytes, sign_up, token_for
from worker.context import WorkerContext
from worker.indexing import index_library
from worker.maintenance import check, delete_orphans, reindex


@pytest.fixture
def data(tmp_path: Path):
    url = f"sqlite:///{tmp_path / 'db.sqlite'}"
    upgrade(url)
    settings = Settings(data_dir=tmp_path / "data", database_url=url,
                        broker_url=f"sqla+sqlite:///{tmp_path / 'broker.db'}",
                        sample_library=False)
    engine = create_engine_for(url)
    context = WorkerContext(settings, session_factory(engine), LocalStorage(settings.storage_dir),
                            TaskQueue(settings))
    with TestClient(create_app(settings)) as api:
        sign_up(api, "ops@example.com")
        as_token(api, token_for(api))
        library = api.post("/libraries", json={"name": "L"}).json()["id"]
        files = [("files", (f"p{i}.jpg", jpeg_bytes(i), "image/jpeg")) for i in range(4)]
        assert api.post(f"/libraries/{library}/images", files=files).json()["accepted"] == 4
    index_library(context, library)
    yield context, library
    engine.dispose()


def states(context: WorkerContext, library: str) -> list[str]:
    with context.sessions() as session:
        return sorted(s.value for s in session.scalars(
            sa.select(Photo.state).where(Photo.library_id == library)))


def test_a_consistent_data_dir_checks_clean(data) -> None:
    context, library = data
    report = check(context)
    assert report.ok, report
    assert report.objects >= 8  # 4 originals and 4 thumbnails


def test_check_finds_orphans_missing_and_damaged_objects(data) -> None:
    context, library = data
    storage = context.storage
    orphan = storage.put_bytes(b"nobody refers to me", suffix=".bin")
    with context.sessions() as session:
        photos = list(session.scalars(sa.select(Photo).where(Photo.library_id == library)))
    missing, damaged = photos[0], photos[1]
    storage.path(missing.original_key).unlink()
    with open(storage.path(damaged.original_key), "r+b") as handle:
        handle.seek(100)
        handle.write(b"\x00\x01\x02")
    shutil.rmtree(context.settings.stores_dir / library)
    report = check(context)
    assert report.orphaned == [orphan]
    assert [p for p, _n, _k in report.missing_originals] == [missing.id]
    assert report.damaged == [damaged.original_key]
    assert report.missing_indexes == [library]
    assert not report.ok
    assert delete_orphans(context, report) == 1 and not storage.exists(orphan)
    # reindex rebuilds the index from the originals; the missing and the damaged one are
    # rejected by name
    reindex(context)
    assert (context.settings.stores_dir / library / "manifest.json").exists()
    with context.sessions() as session:
        gone = session.get(Photo, missing.id)
        assert gone.state == PhotoState.REJECTED and "missing" in gone.reason
        rotten = session.get(Photo, damaged.id)  # its hash is checked before it is decoded
        assert rotten.state == PhotoState.REJECTED and "damaged" in rotten.reason
    assert states(context, library) == ["indexed", "indexed", "rejected", "rejected"]


def test_the_commands_exit_non_zero_on_problems(data) -> None:
    context, _library = data
    env = {k: v for k, v in os.environ.items() if not k.startswith("PHOTOCOLLAGE_")}
    env.update(PHOTOCOLLAGE_DATABASE_URL=context.settings.resolved_database_url,
               PHOTOCOLLAGE_BROKER_URL=context.settings.resolved_broker_url)
    command = [sys.executable, "-m", "worker.cli", "check", "--data-dir",
               str(context.settings.data_dir)]
    clean = subprocess.run(command, env=env, capture_output=True, text=True, timeout=120)
    assert clean.returncode == 0 and "everything is consistent" in clean.stdout, clean.stderr
    context.storage.put_bytes(b"stray", suffix=".bin")
    dirty = subprocess.run(command, env=env, capture_output=True, text=True, timeout=120)
    assert dirty.returncode == 1 and "orphaned object" in dirty.stdout
    fixed = subprocess.run([*command, "--delete-orphans"], env=env, capture_output=True,
                           text=True, timeout=120)
    assert fixed.returncode == 0 and "deleted 1 orphaned" in fixed.stdout
    rebuilt = subprocess.run([sys.executable, "-m", "worker.cli", "reindex", "--data-dir",
                              str(context.settings.data_dir)], env=env, capture_output=True,
                             text=True, timeout=300)
    assert rebuilt.returncode == 0 and "4 photos indexed" in rebuilt.stdout, rebuilt.stderr
