"""A real Celery worker on the local Redis and PostgreSQL runs indexing and collage jobs.

Nothing is eager: the API (in-process, httpx) enqueues on Redis, a worker
subprocess with two pool processes takes the tasks. Checked: photos are indexed
with thumbnails, a job publishes every pass and completes, its matching is
shared by both pool processes, and a job whose worker processes are SIGKILLed
mid-pass is redelivered and completes with the same collage, no pass twice.
"""

from __future__ import annotations

import io
import json
from collections.abc import Iterator

import numpy as np
import pytest
from fastapi.testclient import TestClient
from PIL import Image

from backend.db.migrate import upgrade
from backend.main import create_app
from backend.settings import Settings
from tests.integration.workers import CeleryWorker, service_env, wait_for
from worker.engine.cli import DEMO_TARGET, demo_library, demo_sources

pytestmark = [pytest.mark.redis, pytest.mark.postgres]

PARAMS = {"size": 384, "levels": 3}


@pytest.fixture(scope="module")
def stack(tmp_path_factory, redis_url: str, database_url: str) -> Iterator[dict]:
    import redis

    from tests.integration.conftest import throwaway_schema

    tmp = tmp_path_factory.mktemp("stack")
    client = redis.Redis.from_url(redis_url)
    client.flushdb()
    with throwaway_schema(database_url) as url:
        upgrade(url)
        settings = Settings(data_dir=tmp / "data", database_url=url, broker_url=redis_url,
                            sample_library=False, job_lease_seconds=4.0, match_chunks=12)
        worker = CeleryWorker(service_env(settings), tmp / "worker.log")
        try:
            worker.wait_ready()
            with TestClient(create_app(settings)) as api:
                yield {"api": api, "worker": worker, "settings": settings, "tmp": tmp}
        finally:
            worker.stop()
            client.flushdb()
            client.close()


@pytest.fixture(scope="module")
def library(stack) -> str:
    api: TestClient = stack["api"]
    photos = demo_library(stack["tmp"] / "photos")
    library_id = api.post("/libraries", json={"name": "Samples"}).json()["id"]
    files = [("files", (name, path.read_bytes(), "image/jpeg"))
             for name, path in sorted(photos.items())]
    whole = files[0][1][1]
    # a truncated JPEG: its header passes the upload's check, the decode fails
    files.append(("files", ("corrupt.jpg", whole[: len(whole) // 3], "image/jpeg")))
    body = api.post(f"/libraries/{library_id}/images", files=files).json()
    assert body["accepted"] == len(photos) + 1

    def indexed():
        states = api.get(f"/libraries/{library_id}").json()["states"]
        return states if states["pending"] == 0 else None

    states = wait_for(indexed, timeout=120, what="indexing")
    assert states == {"pending": 0, "indexed": len(photos), "rejected": 1}
    return library_id


def start_job(api: TestClient, library_id: str, seed: int = 5) -> dict:
    target = demo_sources()[DEMO_TARGET]
    response = api.post("/collages", data={"library_id": library_id, "seed": str(seed),
                                           "params": json.dumps(PARAMS)},
                        files={"target": (target.name, target.read_bytes(), "image/png")})
    assert response.status_code == 202, response.text
    return response.json()


def wait_finished(api: TestClient, job_id: str, timeout: float = 180) -> dict:
    def finished():
        job = api.get(f"/collages/{job_id}").json()
        return job if job["state"] in ("succeeded", "failed", "cancelled") else None

    return wait_for(finished, timeout=timeout, interval=0.3, what=f"job {job_id}")


def png(api: TestClient, url: str) -> np.ndarray:
    response = api.get(url)
    assert response.status_code == 200 and response.headers["content-type"] == "image/png"
    return np.asarray(Image.open(io.BytesIO(response.content)))


def pass_events(api: TestClient, job_id: str) -> list[dict]:
    from tests.integration.api.test_collages import read_events

    return [data for _id, kind, data in read_events(api, f"/collages/{job_id}/events")
            if kind == "pass"]


def test_indexing_rejects_the_corrupt_photo_by_name_and_makes_thumbnails(stack, library):
    api = stack["api"]
    rejected = api.get(f"/libraries/{library}/images", params={"state": "rejected"}).json()
    assert [i["name"] for i in rejected["items"]] == ["corrupt.jpg"]
    assert rejected["items"][0]["reason"]
    indexed = api.get(f"/libraries/{library}/images", params={"state": "indexed",
                                                              "limit": 1}).json()["items"][0]
    thumb = api.get(indexed["thumbnail_url"])
    assert thumb.status_code == 200
    assert max(Image.open(io.BytesIO(thumb.content)).size) <= 256
    assert indexed["width"] > 0 and indexed["height"] > 0


@pytest.fixture(scope="module")
def finished_job(stack, library) -> dict:
    job = start_job(stack["api"], library)
    return wait_finished(stack["api"], job["id"])


def test_a_job_runs_to_the_end_publishing_every_pass(stack, finished_job):
    api, job = stack["api"], finished_job
    assert job["state"] == "succeeded", job["error"]
    assert job["percent"] == 100.0 and job["attempts"] == 1
    plan = api.get(job["urls"]["plan"]).json()
    height, width = plan["size"]
    assert max(height, width) == PARAMS["size"]
    result = png(api, job["urls"]["result"])
    assert result.shape == (height, width, 3)
    passes = pass_events(api, job["id"])
    assert [p["level"] for p in passes] == [p["level"] for p in job["passes"]]
    assert 2 <= len(passes) <= PARAMS["levels"]
    for published in passes:
        for kind, url in published["urls"].items():
            image = png(api, url)
            assert image.shape[:2] == (height, width), kind
    # every tile names its library photo, with a thumbnail the API serves
    tile = plan["tiles"][0]["photo"]
    assert api.get(tile["thumbnail"]).status_code == 200
    assert job["metrics"]["accuracy"]["psnr_y"]["0.02"] > 15


def test_matching_is_shared_by_both_worker_processes(stack, finished_job):
    plan = stack["api"].get(finished_job["urls"]["plan"]).json()
    by_worker = plan["matching"]["chunks_by_worker"]
    assert len(by_worker) >= 2, by_worker
    assert all(n > 0 for n in by_worker.values())


def test_a_killed_worker_is_redelivered_and_the_job_completes_the_same(stack, library,
                                                                       finished_job):
    api, worker = stack["api"], stack["worker"]
    job = start_job(api, library)

    def in_second_pass():
        state = api.get(f"/collages/{job['id']}").json()
        return state if state["state"] == "running" and (state["pass_index"] or 0) >= 2 else None

    state = wait_for(in_second_pass, timeout=120, interval=0.05, what="the second pass")
    holder = int(state["worker"].rsplit(":", 1)[1])
    assert worker.kill(holder)
    done = wait_finished(api, job["id"])
    assert done["state"] == "succeeded", done["error"]
    assert done["attempts"] >= 2
    # the same seed makes the same collage
    first = png(api, finished_job["urls"]["result"]).astype(int)
    again = png(api, done["urls"]["result"]).astype(int)
    assert first.shape == again.shape
    assert np.mean(np.abs(first - again) > 2) < 0.001
    # no pass published twice, none lost
    levels = [p["level"] for p in pass_events(api, job["id"])]
    assert levels == sorted(set(levels)) == [p["level"] for p in done["passes"]]
