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
import os
from collections.abc import Iterator

import numpy as np
import pytest
from fastapi.testclient import TestClient
from PIL import Image

from backend.db.migrate import upgrade
from backend.main import create_app
from backend.settings import Settings
from tests.integration.api.conftest import as_token, sign_up, token_for
from tests.integration.api.test_collages import read_events
from tests.integration.workers import CeleryWorker, children, service_env, wait_for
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
                sign_up(api, "worker-tests@example.com")
                as_token(api, token_for(api))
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


def start_job(api: TestClient, library_id: str, seed: int = 5, **params) -> dict:
    target = demo_sources()[DEMO_TARGET]
    response = api.post("/collages", data={"library_id": library_id, "seed": str(seed),
                                           "params": json.dumps(PARAMS | params)},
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
    # the time left, from the first pass measured on (the first job: no history)
    assert all(p["eta_seconds"] is not None and p["eta_seconds"] >= 0 for p in passes)
    assert set(job["timings"]["rates"]) == {"matching_per_work", "compositing_per_work",
                                            "pass_rest_per_megapixel", "finish_per_megapixel"}
    for published in passes:
        for kind, url in published["urls"].items():
            image = png(api, url)
            assert image.shape[:2] == (height, width), kind
    gif = api.get(job["urls"]["animation"])
    assert gif.status_code == 200 and gif.content[:6] == b"GIF89a"
    animation = Image.open(io.BytesIO(gif.content))
    # every pass, then the result, at the collage's own size
    assert animation.n_frames == len(passes) + 1
    assert animation.size == (width, height)
    # every tile names its library photo, with a thumbnail the API serves
    tile = plan["tiles"][0]["photo"]
    assert api.get(tile["thumbnail"]).status_code == 200
    assert job["metrics"]["accuracy"]["psnr_y"]["0.02"] > 15


def test_the_discernibility_measure_arrives_after_the_collage(stack, finished_job):
    api = stack["api"]

    def measured():
        job = api.get(f"/collages/{finished_job['id']}").json()
        return job if "discernibility" in job["metrics"] else None

    job = wait_for(measured, timeout=120, interval=0.5, what="the discernibility measure")
    value = job["metrics"]["discernibility"]
    assert value is not None, "the worker's store has SIFT features: it was measured"
    plan = api.get(job["urls"]["plan"]).json()
    assert plan["metrics"]["discernibility"] == value  # one shape: the job's and the plan's
    for name in ("corrected", "uncorrected"):
        assert value[name]["tiles"] == len(plan["tiles"])
        assert 0.0 <= value[name]["area_share"] <= 1.0
    assert all("recognised" in tile["discernible"] for tile in plan["tiles"])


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


def test_cancel_a_running_job_stops_it(stack, library):
    api = stack["api"]
    job = start_job(api, library, seed=9, size=1536)  # long enough to be cancelled

    def running():
        state = api.get(f"/collages/{job['id']}").json()
        return state["state"] == "running" and state["stage"] not in (None, "starting")

    wait_for(running, timeout=60, interval=0.05, what="the job to start")
    response = api.post(job["urls"]["cancel"])
    assert response.status_code == 200
    done = wait_finished(api, job["id"], timeout=30)
    assert done["state"] == "cancelled"
    assert "result" not in done["urls"]
    kinds = [kind for _id, kind, _data in read_events(api, job["urls"]["events"])]
    assert kinds[-1] == "cancelled" and "done" not in kinds


def test_a_job_that_cannot_run_fails_with_a_reason(stack, library):
    api, settings = stack["api"], stack["settings"]
    job = start_job(api, library, seed=10)
    # the library's index disappears under the job (a broken deployment)
    store = settings.stores_dir / library
    moved = store.with_name(store.name + ".away")
    store.rename(moved)
    try:
        done = wait_finished(api, job["id"])
    finally:
        moved.rename(store)
    assert done["state"] == "failed"
    assert "no indexed photos" in done["error"]
    last = read_events(api, job["urls"]["events"])[-1]
    assert last[1] == "failed" and last[2]["reason"] == done["error"]


def test_print_render_of_a_finished_collage(stack, finished_job):
    api = stack["api"]
    prints = f"/collages/{finished_job['id']}/prints"
    height, width = api.get(finished_job["urls"]["plan"]).json()["size"]
    own = max(height, width)
    assert own in api.get(prints).json()["sizes"]
    file = f"{prints}/{own}.png"
    assert api.get(file).status_code == 404  # a GET never starts a render
    first = api.post(prints, json={"size": own})
    assert first.status_code == 202 and first.json()["state"] in ("queued", "running")

    def rendered():
        listed = {p["size"]: p for p in api.get(prints).json()["items"]}
        return listed[own] if listed[own]["state"] == "succeeded" else None

    done = wait_for(rendered, timeout=120, interval=0.5, what="the print render")
    assert done["percent"] == 100.0 and done["attempts"] == 1 and done["urls"]["file"] == file
    response = api.get(file)
    assert response.headers["content-type"] == "image/png"
    image = Image.open(io.BytesIO(response.content))
    assert max(image.size) == own
    assert abs(image.size[0] / image.size[1] - width / height) < 0.01
    again = api.post(prints, json={"size": own})  # the same render, not a second one
    assert again.status_code == 200 and again.json()["id"] == first.json()["id"]
    assert api.post(prints, json={"size": 10**6}).status_code == 422


def _rendered(api, prints: str, ids: set[str]) -> dict[str, dict] | None:
    """The renders ``ids`` once all are finished (None while one runs)."""
    listed = {p["id"]: p for p in api.get(prints).json()["items"] if p["id"] in ids}
    states = {p["state"] for p in listed.values()}
    assert "failed" not in states, listed
    return listed if states == {"succeeded"} else None


def test_jpeg_and_tiff_prints_carry_the_dpi_asked_for(stack, finished_job):
    api = stack["api"]
    prints = f"/collages/{finished_job['id']}/prints"
    asked = {  # body -> (long side, dpi, media type)
        "jpeg": ({"length": 5, "unit": "cm", "dpi": 300, "format": "jpeg", "quality": 80},
                 round(5 / 2.54 * 300), 300, "image/jpeg"),
        "tiff": ({"length": 2, "unit": "in", "dpi": 150, "format": "tiff"}, 300, 150,
                 "image/tiff"),
    }
    ids = {}
    for kind, (body, *_rest) in asked.items():
        answer = api.post(prints, json=body)
        assert answer.status_code == 202, answer.text
        assert answer.json()["format"] == kind and answer.json()["dpi"] == body["dpi"]
        ids[answer.json()["id"]] = kind
    done = wait_for(lambda: _rendered(api, prints, set(ids)), timeout=180, interval=0.5,
                    what="the JPEG and TIFF prints")
    for print_id, kind in ids.items():
        _body, side, dpi, media = asked[kind]
        render = done[print_id]
        assert render["size"] == side and render["upscale"] > 0, render
        response = api.get(render["urls"]["file"])
        assert response.headers["content-type"] == media
        assert "attachment" in response.headers["content-disposition"]
        image = Image.open(io.BytesIO(response.content))
        assert image.format == kind.upper() and max(image.size) == side
        assert tuple(round(v) for v in image.info["dpi"]) == (dpi, dpi)
    jpeg = next(done[i] for i, k in ids.items() if k == "jpeg")
    assert jpeg["quality"] == 80
    # what the page says before a render (sharp up to N px) is what the render measured
    sharp = api.get(prints).json()["sharp_size"]
    for render in done.values():
        assert abs(render["upscale"] - 2 * render["size"] / sharp) < 0.02 * render["upscale"]
        assert (render["upscaled_tiles"] > 0) == (render["size"] > sharp), (render, sharp)
    # physical sizes are converted, not restricted to the pixel set, but stay in bounds
    assert api.post(prints, json={"length": 500, "unit": "cm", "dpi": 300}).status_code == 422
    assert api.post(prints, json={"size": 4000, "format": "png", "quality": 70}).status_code == 422


def test_the_deep_zoom_pyramid_is_the_print_pixel_for_pixel(stack, finished_job):
    api = stack["api"]
    collage = finished_job["id"]
    prints = f"/collages/{collage}/prints"
    own = max(api.get(finished_job["urls"]["plan"]).json()["size"])
    assert api.get(f"/collages/{collage}/zoom.dzi").status_code == 404  # none asked for
    ids = {api.post(prints, json={"size": own, "format": "dzi"}).json()["id"],
           api.post(prints, json={"size": own}).json()["id"]}
    done = wait_for(lambda: _rendered(api, prints, ids), timeout=180, interval=0.5,
                    what="the pyramid and the PNG print")
    pyramid = next(p for p in done.values() if p["format"] == "dzi")
    assert "file" not in pyramid["urls"]
    dzi = api.get(pyramid["urls"]["zoom"])
    assert dzi.headers["content-type"].startswith("application/xml")
    assert "immutable" in dzi.headers["cache-control"]
    assert f'Width="{own}"' in dzi.text or f'Height="{own}"' in dzi.text
    latest = api.get(f"/collages/{collage}/zoom.dzi")  # the largest: may change, revalidated
    assert latest.text == dzi.text and "no-cache" in latest.headers["cache-control"]
    print_png = png(api, f"{prints}/{own}.png").astype(int)
    deepest = int(np.ceil(np.log2(own)))
    tile = api.get(f"/collages/{collage}/zoom_files/{deepest}/1_0.jpg", params={"size": own})
    assert tile.headers["content-type"] == "image/jpeg"
    assert tile.headers["x-content-type-options"] == "nosniff"
    pixels = np.asarray(Image.open(io.BytesIO(tile.content)).convert("RGB")).astype(int)
    # tile (col 1, row 0) starts one overlap pixel before column 254
    crop = print_png[:pixels.shape[0], 253:253 + pixels.shape[1]]
    assert pixels.shape == crop.shape
    error = np.abs(pixels - crop).mean()
    print(f"deepest tile vs the print: mean abs error {error:.2f}")
    assert error < 3.5  # JPEG error at quality 90, not another picture
    shifted = print_png[:pixels.shape[0], 254:253 + pixels.shape[1]]  # one pixel off
    assert np.abs(pixels[:, :-1] - shifted).mean() > 1.5 * error  # so it is aligned
    outside = api.get(f"/collages/{collage}/zoom_files/{deepest}/99_0.jpg", params={"size": own})
    assert outside.status_code == 404


def test_rerun_runs_with_the_changed_parameter(stack, finished_job):
    api = stack["api"]
    rerun = api.post(finished_job["urls"]["rerun"], json={"params": {"levels": 2}}).json()
    done = wait_finished(api, rerun["id"])
    assert done["state"] == "succeeded", done["error"]
    assert 1 <= len(done["passes"]) <= 2
    plan = api.get(done["urls"]["plan"]).json()
    assert plan["params"]["levels"] == 2 and plan["seed"] == finished_job["seed"]


def test_label_map_matches_the_plan(stack, finished_job):
    api = stack["api"]
    plan = api.get(finished_job["urls"]["plan"]).json()
    rgb = png(api, finished_job["urls"]["labels"]).astype(int)
    labels = rgb[..., 0] + 256 * rgb[..., 1]
    assert labels.shape == tuple(plan["size"])
    assert labels.max() == len(plan["tiles"]) - 1
    for tile in plan["tiles"][:5]:
        r0, c0, r1, c1 = tile["bbox"]
        assert (labels[r0:r1, c0:c1] == tile["id"]).sum() == tile["area"]
    targets = api.get("/targets").json()
    assert finished_job["target_id"] in {t["id"] for t in targets["items"]}


def test_the_worker_runs_niced_so_the_api_keeps_the_cpu(stack) -> None:
    worker = stack["worker"]
    pids = [worker.process.pid, *children(worker.process.pid)]
    ours = os.getpriority(os.PRIO_PROCESS, 0)
    assert {os.getpriority(os.PRIO_PROCESS, pid) - ours for pid in pids} == {
        min(stack["settings"].worker_nice, 19 - ours)}
