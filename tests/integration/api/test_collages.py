"""Collage jobs through the REST API, before any worker runs them (SQLite and PostgreSQL)."""

from __future__ import annotations

import io
import json
import zipfile

import numpy as np
from fastapi.testclient import TestClient

from backend.db.models import Collage, CollagePass, CollageState
from backend.db.session import create_engine_for, session_factory
from backend.settings import Settings
from backend.storage import LocalStorage
from tests.integration.api.conftest import jpeg_bytes, png_bytes, queued_tasks
from tests.integration.api.test_libraries import error_of
from tests.integration.workers import parse_sse


def post_collage(client: TestClient, library_id: str, **fields):
    params = fields.pop("params", {"size": 256})
    data = {"library_id": library_id, "params": json.dumps(params), **fields}
    files = {"target": ("target.jpg", jpeg_bytes(99, (120, 160)), "image/jpeg")}
    return client.post("/collages", data=data, files=files)


def read_events(client: TestClient, url: str, **headers) -> list[tuple[int, str, dict]]:
    with client.stream("GET", url, headers=headers) as response:
        assert response.status_code == 200
        assert response.headers["content-type"].startswith("text/event-stream")
        return parse_sse(response.iter_lines())


def test_params_schema_has_every_parameter_with_range_and_presets(client: TestClient) -> None:
    schema = client.get("/params/schema").json()
    levels = schema["properties"]["levels"]
    assert {"default", "minimum", "maximum", "description"} <= set(levels)
    assert set(schema["x-presets"]) == {"discernible", "balanced", "accurate"}


def test_post_collage_queues_a_job(client: TestClient, settings: Settings,
                                   photos_uploaded: str) -> None:
    response = post_collage(client, photos_uploaded, seed="7", preset="accurate")
    assert response.status_code == 202
    job = response.json()
    assert response.headers["location"] == f"/collages/{job['id']}"
    assert job["state"] == "queued" and job["seed"] == 7 and job["preset"] == "accurate"
    assert job["params"]["size"] == 256 and job["params"]["levels"] == 3  # accurate preset
    assert job["passes_planned"] == 3 and job["passes"] == []
    assert queued_tasks(settings, "collage") == 1
    assert client.get(job["urls"]["self"]).json()["id"] == job["id"]
    listed = client.get("/collages").json()
    assert listed["total"] == 1 and listed["items"][0]["id"] == job["id"]
    # the target is kept and can be reused by id
    target = client.get(f"/targets/{job['target_id']}").json()
    assert (target["width"], target["height"]) == (160, 120)
    again = client.post("/collages", json={"library_id": photos_uploaded,
                                           "target_id": job["target_id"]})
    assert again.status_code == 202 and again.json()["target_id"] == job["target_id"]
    assert queued_tasks(settings, "collage") == 2


def test_invalid_parameters_name_the_parameter(client: TestClient, photos_uploaded: str) -> None:
    response = post_collage(client, photos_uploaded, params={"levels": 99})
    assert response.status_code == 422
    error = error_of(response)
    assert error["details"]["parameter"] == "levels" and "levels" in error["message"]
    unknown = post_collage(client, photos_uploaded, params={"colour": 1})
    assert unknown.status_code == 422 and "colour" in error_of(unknown)["message"]
    preset = post_collage(client, photos_uploaded, preset="best")
    assert preset.status_code == 422 and error_of(preset)["code"] == "invalid_preset"
    assert error_of(preset)["details"]["parameter"] == "preset"
    assert error_of(preset)["message"].startswith("unknown preset 'best'; choose one of ")
    bad_json = client.post("/collages", data={"library_id": photos_uploaded, "params": "{"},
                           files={"target": ("t.jpg", jpeg_bytes(1), "image/jpeg")})
    assert bad_json.status_code == 422 and error_of(bad_json)["details"]["field"] == "params"
    assert client.get("/collages").json()["total"] == 0


def test_collage_errors(client: TestClient, library_id: str, photos_uploaded: str) -> None:
    no_target = client.post("/collages", json={"library_id": photos_uploaded})
    assert no_target.status_code == 422 and error_of(no_target)["code"] == "target_required"
    unknown = post_collage(client, "no-such-library")
    assert unknown.status_code == 404
    empty = client.post("/libraries", json={"name": "Empty"}).json()["id"]
    too_small = post_collage(client, empty)
    assert too_small.status_code == 409 and error_of(too_small)["code"] == "library_too_small"
    # 4 photos cannot fill the tiles once each: refused before the job exists, in words
    # that say what to do
    before = client.get("/collages").json()["total"]
    once = post_collage(client, photos_uploaded, params={"size": 256, "max_uses": 1})
    assert once.status_code == 409 and error_of(once)["details"]["field"] == "max_uses"
    assert "this library has 4" in error_of(once)["message"]
    assert "allow each photo" in error_of(once)["message"]
    assert client.get("/collages").json()["total"] == before
    not_image = client.post("/collages", data={"library_id": photos_uploaded},
                            files={"target": ("t.jpg", b"GIF89a-broken", "image/jpeg")})
    assert not_image.status_code == 422 and error_of(not_image)["details"]["field"] == "target"
    assert client.get("/collages/nope").status_code == 404
    assert client.get("/collages/nope/events").status_code == 404


def test_cancel_a_queued_job_and_the_event_stream_replays(client: TestClient,
                                                          photos_uploaded: str) -> None:
    job = post_collage(client, photos_uploaded).json()
    cancelled = client.post(job["urls"]["cancel"])
    assert cancelled.status_code == 200 and cancelled.json()["state"] == "cancelled"
    assert error_of(client.post(job["urls"]["cancel"]))["code"] == "job_finished"
    events = read_events(client, job["urls"]["events"])
    assert [e[1] for e in events] == ["state", "cancelled"]
    assert events[0][0] < events[1][0]
    # a reconnect with Last-Event-ID gets only what came after
    resumed = read_events(client, job["urls"]["events"], **{"Last-Event-ID": str(events[0][0])})
    assert [e[1] for e in resumed] == ["cancelled"]
    by_query = read_events(client, f"{job['urls']['events']}?last_event_id={events[0][0]}")
    assert [e[0] for e in by_query] == [events[1][0]]


def test_results_of_an_unfinished_job_are_not_ready(client: TestClient,
                                                    photos_uploaded: str) -> None:
    job = post_collage(client, photos_uploaded).json()
    result = client.get(f"/collages/{job['id']}/result.png")
    assert result.status_code == 409 and error_of(result)["code"] == "not_ready"
    assert client.get(f"/collages/{job['id']}/plan").status_code == 409
    assert client.get(f"/collages/{job['id']}/passes/0/collage.png").status_code == 404
    assert client.get(f"/collages/{job['id']}/passes/0/other.png").status_code == 404
    early = client.post(f"/collages/{job['id']}/prints", json={"size": 4000})
    assert early.status_code == 409 and error_of(early)["code"] == "not_ready"
    assert client.get(f"/collages/{job['id']}/prints").json() == {"items": [], "sizes": [],
                                                                "sharp_size": None}
    assert client.get(f"/collages/{job['id']}/prints/4000.png").status_code == 404


def test_every_pass_downloads_as_one_zip(client: TestClient, settings: Settings,
                                        photos_uploaded: str) -> None:
    job = post_collage(client, photos_uploaded).json()
    early = client.get(f"/collages/{job['id']}/passes.zip")
    assert early.status_code == 409 and error_of(early)["code"] == "not_ready"
    # made finished in the database, with two passes of real stored images
    storage = LocalStorage(settings.storage_dir)
    keys = [storage.put_bytes(png_bytes(np.full((8, 12, 3), 40 * i, np.uint8)), suffix=".png")
            for i in range(5)]
    engine = create_engine_for(settings.resolved_database_url)
    with session_factory(engine)() as session:
        row = session.get(Collage, job["id"])
        row.state, row.result_key = CollageState.SUCCEEDED, keys[4]
        for level in (1, 0):
            session.add(CollagePass(collage_id=job["id"], level=level,
                                    image_key=keys[2 * level],
                                    error_map_key=keys[2 * level + 1], metrics={}))
        session.commit()
    engine.dispose()
    answer = client.get(f"/collages/{job['id']}/passes.zip")
    assert answer.status_code == 200, answer.text
    assert answer.headers["content-type"] == "application/zip"
    assert answer.headers["content-disposition"].startswith("attachment;")
    archive = zipfile.ZipFile(io.BytesIO(answer.content))
    assert archive.testzip() is None
    assert archive.namelist() == ["pass-1.png", "pass-1-error-map.png", "pass-2.png",
                                  "pass-2-error-map.png", "result.png"]
    for name, key in zip(archive.namelist(), keys, strict=True):
        assert archive.read(name) == storage.read_bytes(key), name


def test_rerun_keeps_the_target_and_seed_and_applies_changes(client: TestClient,
                                                             settings: Settings,
                                                             photos_uploaded: str) -> None:
    job = post_collage(client, photos_uploaded, seed="11").json()
    rerun = client.post(job["urls"]["rerun"], json={"params": {"levels": 2}})
    assert rerun.status_code == 202
    new = rerun.json()
    assert new["parent_id"] == job["id"] and new["target_id"] == job["target_id"]
    assert new["seed"] == 11 and new["params"]["levels"] == 2
    assert new["params"]["size"] == 256  # the rest as before
    fresh = client.post(job["urls"]["rerun"], json={"new_seed": True}).json()
    assert fresh["params"] == job["params"]
    invalid = client.post(job["urls"]["rerun"], json={"params": {"size": 1}})
    assert invalid.status_code == 422 and error_of(invalid)["details"]["parameter"] == "size"
    assert queued_tasks(settings, "collage") == 3


def test_too_many_jobs_is_429(client: TestClient, settings: Settings,
                              photos_uploaded: str) -> None:
    settings.max_concurrent_jobs = 2
    assert post_collage(client, photos_uploaded).status_code == 202
    assert post_collage(client, photos_uploaded).status_code == 202
    response = post_collage(client, photos_uploaded)
    assert response.status_code == 429 and error_of(response)["code"] == "too_many_jobs"


def test_openapi_and_docs_are_served(client: TestClient) -> None:
    paths = client.get("/openapi.json").json()["paths"]
    assert "/collages/{collage_id}/events" in paths and "/libraries/{library_id}/images" in paths
    assert client.get("/docs").status_code == 200
    assert client.get("/health").json() == {"status": "ok"}
