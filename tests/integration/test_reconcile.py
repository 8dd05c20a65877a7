"""The reconciler re-sends the tasks of jobs no worker holds: a Redis that lost its
queue (restart, flush) loses no job; a dead worker's job is picked up again."""

from __future__ import annotations

import json
from datetime import timedelta

import pytest
from fastapi.testclient import TestClient

from backend.db.migrate import upgrade
from backend.db.models import Collage, CollageState, PrintJob
from backend.main import create_app
from backend.queue import RENDER_PRINT, TaskQueue
from backend.services import job_lease
from backend.settings import Settings
from tests.integration.api.conftest import as_token, jpeg_bytes, sign_up, token_for
from tests.integration.workers import CeleryWorker, service_env, wait_for

pytestmark = [pytest.mark.redis]


@pytest.fixture
def setup(tmp_path, redis_url, redis_client):
    url = f"sqlite:///{tmp_path / 'db.sqlite'}"
    upgrade(url)
    settings = Settings(data_dir=tmp_path / "data", database_url=url, broker_url=redis_url,
                        sample_library=False, reconcile_seconds=0, job_lease_seconds=4)
    with TestClient(create_app(settings)) as api:
        sign_up(api, "r@example.com")
        as_token(api, token_for(api))
        library = api.post("/libraries", json={"name": "L"}).json()["id"]
        files = [("files", (f"p{i}.jpg", jpeg_bytes(i, (120, 160)), "image/jpeg"))
                 for i in range(6)]
        api.post(f"/libraries/{library}/images", files=files)
        yield api, settings, library, redis_client


def post_job(api, library) -> str:
    response = api.post("/collages", data={"library_id": library,
                                           "params": json.dumps({"size": 192, "levels": 2})},
                        files={"target": ("t.jpg", jpeg_bytes(50, (120, 160)), "image/jpeg")})
    assert response.status_code == 202, response.text
    return response.json()["id"]


def test_a_lost_queue_is_refilled_from_the_database(setup) -> None:
    api, settings, library, redis = setup
    job_id = post_job(api, library)
    assert redis.llen("collage") == 1
    redis.flushdb()  # the broker lost everything
    assert redis.llen("collage") == 0
    sessions = api.app.state.sessions
    queue = TaskQueue(settings)
    with sessions() as session:
        assert job_lease.reconcile(session, queue) == []  # sent recently: left alone
        assert job_lease.reconcile(session, queue, requeue_after=timedelta(0)) == [job_id]
    assert redis.llen("collage") == 1
    # a running job: left alone while its heartbeat is fresh, re-sent when stale
    with sessions() as session:
        job = session.get(Collage, job_id)
        job.state, job.heartbeat_at = CollageState.RUNNING, job_lease.now()
        session.commit()
        assert job_lease.reconcile(session, queue, requeue_after=timedelta(0)) == []
        job.heartbeat_at = job_lease.now() - timedelta(minutes=5)
        session.commit()
        assert job_lease.reconcile(session, queue, requeue_after=timedelta(0)) == [job_id]
    queue.close()


def test_a_print_no_worker_holds_is_sent_again(setup) -> None:
    api, settings, library, redis = setup
    job_id = post_job(api, library)
    sessions = api.app.state.sessions
    queue = TaskQueue(settings)
    with sessions() as session:
        session.get(Collage, job_id).state = CollageState.SUCCEEDED
        render = PrintJob(collage_id=job_id, size=4000, state=CollageState.RUNNING,
                          attempts=1, heartbeat_at=job_lease.now())
        session.add(render)
        session.commit()
        redis.flushdb()
        assert job_lease.reconcile(session, queue, requeue_after=timedelta(0)) == []
        render.heartbeat_at = job_lease.now() - timedelta(minutes=5)  # its worker died
        session.commit()
        assert job_lease.reconcile(session, queue, requeue_after=timedelta(0)) == [render.id]
    message = json.loads(redis.lindex("collage", 0))
    assert message["headers"]["task"] == RENDER_PRINT
    queue.close()


def test_a_job_whose_message_was_lost_still_completes(setup, tmp_path) -> None:
    api, settings, library, redis = setup
    job_id = post_job(api, library)
    redis.flushdb()
    queue = TaskQueue(settings)
    with api.app.state.sessions() as session:
        job_lease.reconcile(session, queue, requeue_after=timedelta(0))
    queue.close()
    worker = CeleryWorker(service_env(settings), tmp_path / "worker.log")
    try:
        worker.wait_ready()

        def finished():
            job = api.get(f"/collages/{job_id}").json()
            return job if job["state"] in ("succeeded", "failed") else None

        job = wait_for(finished, timeout=120, what="the job")
    finally:
        worker.stop()
    assert job["state"] == "succeeded", job["error"]
