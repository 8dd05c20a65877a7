"""The backup drill, once per database: make a collage, ``photocollage backup``,
wipe the database and the data directory, ``photocollage restore``, and find the
same collage (byte for byte), the same photos and a consistent installation."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import sqlalchemy as sa
from fastapi.testclient import TestClient
from sqlalchemy.engine import make_url

from backend.db.migrate import upgrade
from backend.db.session import create_engine_for, session_factory
from backend.main import create_app
from backend.queue import TaskQueue
from backend.settings import Settings
from backend.storage import LocalStorage
from tests.integration.api.conftest import as_token, jpeg_bytes, sign_up, token_for
from worker import collage_job, indexing, maintenance
from worker.context import WorkerContext


def photocollage(*args: str, settings: Settings) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if not k.startswith("PHOTOCOLLAGE_")}
    env.update(PHOTOCOLLAGE_DATABASE_URL=settings.resolved_database_url,
               PHOTOCOLLAGE_DATA_DIR=str(settings.data_dir))
    return subprocess.run([sys.executable, "-m", "worker.cli", *args], env=env,
                          capture_output=True, text=True, timeout=300)


def context_for(settings: Settings) -> tuple[WorkerContext, sa.Engine]:
    engine = create_engine_for(settings.resolved_database_url)
    return WorkerContext(settings, session_factory(engine), LocalStorage(settings.storage_dir),
                         TaskQueue(settings)), engine


def make_collage(api: TestClient, settings: Settings) -> tuple[str, str]:
    library = api.post("/libraries", json={"name": "Holiday"}).json()["id"]
    files = [("files", (f"p{i}.jpg", jpeg_bytes(i, (120, 160)), "image/jpeg")) for i in range(6)]
    assert api.post(f"/libraries/{library}/images", files=files).status_code == 200
    context, engine = context_for(settings)
    try:
        indexing.index_library(context, library)
        response = api.post("/collages", data={"library_id": library, "seed": "3",
                                               "params": json.dumps({"size": 192})},
                            files={"target": ("t.jpg", jpeg_bytes(50, (120, 160)), "image/jpeg")})
        assert response.status_code == 202, response.text
        job_id = response.json()["id"]
        assert collage_job.run(context, job_id) == "succeeded"
    finally:
        context.queue.close()
        engine.dispose()
    return library, job_id


def snapshot(api: TestClient, library: str, job_id: str) -> dict:
    job = api.get(f"/collages/{job_id}").json()
    result = api.get(job["urls"]["result"])
    assert result.status_code == 200
    photos = api.get(f"/libraries/{library}/images").json()["items"]
    return {"state": job["state"], "metrics": job["metrics"], "passes": len(job["passes"]),
            "result": hashlib.sha256(result.content).hexdigest(),
            "photos": sorted((p["name"], p["state"]) for p in photos)}


def wipe(settings: Settings) -> None:
    shutil.rmtree(settings.data_dir)
    url = make_url(settings.resolved_database_url)
    if url.get_backend_name() == "sqlite":
        Path(url.database).unlink()
        return
    schema = url.query["options"].split("=", 1)[1]
    admin = sa.create_engine(url.difference_update_query(["options"]))
    with admin.begin() as connection:
        connection.execute(sa.text(f'DROP SCHEMA "{schema}" CASCADE'))
    admin.dispose()


@pytest.fixture(params=["sqlite", pytest.param("postgres", marks=pytest.mark.postgres)])
def settings(request, tmp_path) -> Settings:
    if request.param == "sqlite":
        url = f"sqlite:///{tmp_path / 'db' / 'photocollage.db'}"
        (tmp_path / "db").mkdir()
    else:
        url = request.getfixturevalue("pg_schema_url")
    upgrade(url)
    return Settings(data_dir=tmp_path / "data", database_url=url,
                    broker_url=f"sqla+sqlite:///{tmp_path / 'broker.db'}",
                    sample_library=False, reconcile_seconds=0)


def test_backup_wipe_restore_gives_the_same_collages(settings: Settings, tmp_path) -> None:
    with TestClient(create_app(settings)) as api:
        sign_up(api, "backup@example.com")
        token = token_for(api)
        as_token(api, token)
        library, job_id = make_collage(api, settings)
        before = snapshot(api, library, job_id)
    backup_dir = tmp_path / "backup"
    made = photocollage("backup", str(backup_dir), settings=settings)
    assert made.returncode == 0, made.stderr
    assert "6 photos" in made.stdout and "1 collages" in made.stdout, made.stdout
    refused = photocollage("restore", str(backup_dir), settings=settings)
    assert refused.returncode == 1 and "empty installation" in refused.stderr

    wipe(settings)
    restored = photocollage("restore", str(backup_dir), settings=settings)
    assert restored.returncode == 0, restored.stderr

    with TestClient(create_app(settings)) as api:
        as_token(api, token)  # tokens are rows too: the same one works again
        assert snapshot(api, library, job_id) == before
    context, engine = context_for(settings)
    try:
        report = maintenance.check(context)
    finally:
        context.queue.close()
        engine.dispose()
    assert report.ok, report  # originals whole, indexes present, nothing orphaned


def test_backup_refuses_a_used_folder_and_restore_a_non_backup(settings, tmp_path) -> None:
    (tmp_path / "used").mkdir()
    (tmp_path / "used" / "something").write_text("x")
    made = photocollage("backup", str(tmp_path / "used"), settings=settings)
    assert made.returncode == 1 and "not empty" in made.stderr
    restored = photocollage("restore", str(tmp_path / "used"), settings=settings)
    assert restored.returncode == 1 and "not a Photocollage backup" in restored.stderr
