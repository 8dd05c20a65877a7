"""A full or read-only data disk (a real tmpfs): uploads keep what fitted and name
what did not, a job fails saying why, nothing partial is ever visible, and the
library stays consistent (`photocollage check` finds nothing wrong)."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest
from fastapi.testclient import TestClient
from PIL import Image

from backend.db.migrate import upgrade
from backend.db.models import Collage, CollageState
from backend.db.session import create_engine_for, session_factory
from backend.main import create_app
from backend.queue import TaskQueue
from backend.settings import Settings
from backend.storage import LocalStorage
from tests.integration.api.conftest import as_token, jpeg_bytes, sign_up, token_for
from worker import collage_job, indexing, maintenance
from worker.context import WorkerContext


def noise_jpeg(seed: int) -> bytes:
    """About 0.5 MB: noise does not compress."""
    pixels = np.random.default_rng(seed).integers(0, 256, (600, 800, 3), dtype=np.uint8)
    out = io.BytesIO()
    Image.fromarray(pixels).save(out, "JPEG", quality=95)
    return out.getvalue()


@pytest.fixture
def service(small_disk, tmp_path):
    url = f"sqlite:///{tmp_path / 'db.sqlite'}"  # the database is on another disk
    upgrade(url)
    settings = Settings(data_dir=small_disk.path / "data", database_url=url,
                        broker_url=f"sqla+sqlite:///{tmp_path / 'broker.db'}",
                        sample_library=False, reconcile_seconds=0)
    with TestClient(create_app(settings)) as api:
        sign_up(api, "disk@example.com")
        as_token(api, token_for(api))
        library = api.post("/libraries", json={"name": "L"}).json()["id"]
        yield api, settings, library, small_disk


def upload(api, library, files):
    response = api.post(f"/libraries/{library}/images", files=[
        ("files", (name, data, "image/jpeg")) for name, data in files])
    assert response.status_code == 200, response.text
    return {r["name"]: r for r in response.json()["files"]}


def assert_consistent(settings: Settings) -> None:
    """Nothing half-written under the storage, every row's object whole."""
    storage = LocalStorage(settings.storage_dir)
    assert not any((storage.root / ".tmp").iterdir())
    engine = create_engine_for(settings.resolved_database_url)
    context = WorkerContext(settings, session_factory(engine), storage, None)
    report = maintenance.check(context)
    engine.dispose()
    assert not (report.orphaned or report.missing_originals or report.missing_objects
                or report.damaged), report


def test_an_upload_to_a_full_disk_keeps_what_fitted_and_names_the_rest(service) -> None:
    api, settings, library, _disk = service
    files = [(f"big{i}.jpg", noise_jpeg(i)) for i in range(8)]  # ~4 MB on a 2 MiB disk
    results = upload(api, library, files)
    accepted = [n for n, r in results.items() if r["status"] == "accepted"]
    rejected = {n: r["reason"] for n, r in results.items() if r["status"] == "rejected"}
    assert accepted and rejected and len(accepted) + len(rejected) == 8
    assert all("storage is full" in reason for reason in rejected.values()), rejected
    # what was accepted is whole and listed; nothing else is
    body = api.get(f"/libraries/{library}/images").json()
    assert sorted(p["name"] for p in body["items"]) == sorted(accepted)
    assert_consistent(settings)
    # a target upload says so too (507, nothing queued)
    response = api.post("/collages", data={"library_id": library},
                        files={"target": ("t.jpg", noise_jpeg(99), "image/jpeg")})
    assert response.status_code == 507, response.text
    assert response.json()["error"]["code"] == "storage_unavailable"
    assert api.get("/collages").json()["total"] == 0


def test_an_upload_to_a_read_only_disk_is_refused_by_name(service) -> None:
    api, settings, library, disk = service
    upload(api, library, [("early.jpg", jpeg_bytes(1, (60, 80)))])
    disk.read_only()
    try:
        results = upload(api, library, [("late.jpg", jpeg_bytes(2, (60, 80)))])
    finally:
        disk.writable()
    assert results["late.jpg"]["status"] == "rejected"
    assert "read-only" in results["late.jpg"]["reason"]
    assert_consistent(settings)


def test_a_job_on_a_full_disk_fails_saying_so(service) -> None:
    api, settings, library, disk = service
    upload(api, library, [(f"p{i}.jpg", jpeg_bytes(i, (120, 160))) for i in range(6)])
    engine = create_engine_for(settings.resolved_database_url)
    queue = TaskQueue(settings)
    context = WorkerContext(settings, session_factory(engine), LocalStorage(settings.storage_dir),
                            queue)
    try:
        indexing.index_library(context, library)
        response = api.post("/collages", data={"library_id": library,
                                               "params": json.dumps({"size": 192})},
                            files={"target": ("t.jpg", jpeg_bytes(50, (120, 160)), "image/jpeg")})
        assert response.status_code == 202, response.text
        job_id = response.json()["id"]
        disk.fill()
        assert collage_job.run(context, job_id) == "failed"
        with context.sessions() as session:
            job = session.get(Collage, job_id)
            assert job.state == CollageState.FAILED
            assert "storage is full" in job.error, job.error
            assert job.result_key is None
    finally:
        queue.close()
        engine.dispose()
    (disk.path / "filler").unlink()
    assert_consistent(settings)
