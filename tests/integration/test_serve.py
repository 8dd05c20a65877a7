"""End to end: ``photocollage serve`` (the embedded default) in a subprocess.

SQLite database, SQLite broker, its own Celery worker: a fresh data folder gets
the "Sample photos" library; we upload a library, make a collage over HTTP,
follow it over SSE (reconnecting with Last-Event-ID half-way), download the
result, plan and pass images; then kill the worker's processes mid-job and see
the job complete; Ctrl-C stops everything cleanly.
"""

from __future__ import annotations

import io
import json
import os
import signal
import subprocess
from collections.abc import Iterator
from pathlib import Path

import httpx
import numpy as np
import pytest
from PIL import Image

from tests.integration.api.conftest import jpeg_bytes, zip_bytes
from tests.integration.workers import children, free_port, parse_sse, start_serve, wait_for
from worker.engine.cli import demo_sources


class Served:
    def __init__(self, process: subprocess.Popen, base: str, log: Path) -> None:
        self.process, self.base, self.log = process, base, log
        self.http = httpx.Client(base_url=base, timeout=30)

    def worker_pool(self) -> list[int]:
        """PIDs of the Celery pool processes (grandchildren of serve)."""
        masters = [p for p in children(self.process.pid)
                   if b"celery" in Path(f"/proc/{p}/cmdline").read_bytes()]
        return [child for master in masters for child in children(master)]


@pytest.fixture(scope="module")
def served(tmp_path_factory) -> Iterator[Served]:
    tmp = tmp_path_factory.mktemp("serve")
    port = free_port()
    log = tmp / "serve.log"
    process = start_serve(tmp / "data", port, log, job_lease_seconds="4")
    served = Served(process, f"http://127.0.0.1:{port}", log)

    def up():
        if process.poll() is not None:
            raise RuntimeError(f"serve exited: {log.read_text()[-3000:]}")
        try:
            return served.http.get("/health").status_code == 200
        except httpx.TransportError:
            return False

    try:
        wait_for(up, timeout=90, what="photocollage serve")
        # the first visitor creates the administrator; scripts then use an API token
        answer = served.http.post("/auth/signup", json={"email": "admin@example.com",
                                                        "password": "correct horse battery"})
        assert answer.status_code == 201, answer.text
        token = served.http.post("/tokens", json={"name": "e2e"},
                                 headers={"X-CSRF-Token": answer.json()["csrf_token"]})
        served.http.cookies.clear()
        served.http.headers["Authorization"] = f"Bearer {token.json()['token']}"
        yield served
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
        served.http.close()


def sse(served: Served, url: str, *, last_event_id: int | None = None,
        stop_after: int | None = None) -> list[tuple[int, str, dict]]:
    headers = {"Last-Event-ID": str(last_event_id)} if last_event_id else {}
    with served.http.stream("GET", url, headers=headers, timeout=120) as response:
        assert response.status_code == 200
        return parse_sse(response.iter_lines(), stop_after=stop_after)


def png(served: Served, url: str) -> np.ndarray:
    response = served.http.get(url)
    assert response.status_code == 200 and response.headers["content-type"] == "image/png"
    return np.asarray(Image.open(io.BytesIO(response.content)))


@pytest.fixture(scope="module")
def sample_library(served: Served) -> str:
    libraries = served.http.get("/libraries").json()["items"]
    samples = [lib for lib in libraries if lib["name"] == "Sample photos"]
    assert len(samples) == 1  # made on first start
    library_id = samples[0]["id"]

    def indexed():
        states = served.http.get(f"/libraries/{library_id}").json()["states"]
        return states["pending"] == 0 and states["indexed"] >= 20

    wait_for(indexed, timeout=120, what="the sample library to be indexed")
    return library_id


def start(served: Served, library_id: str) -> dict:
    target = demo_sources()["astronaut.png"]
    response = served.http.post(
        "/collages", data={"library_id": library_id, "seed": "3",
                           "params": json.dumps({"size": 384, "levels": 3})},
        files={"target": ("astronaut.png", target.read_bytes(), "image/png")})
    assert response.status_code == 202, response.text
    return response.json()


def test_upload_a_library(served: Served) -> None:
    library = served.http.post("/libraries", json={"name": "Mine"}).json()
    files = [("files", (f"p{i}.jpg", jpeg_bytes(i), "image/jpeg")) for i in range(6)]
    files.append(("files", ("more.zip", zip_bytes({f"z{i}.jpg": jpeg_bytes(50 + i)
                                                   for i in range(4)}), "application/zip")))
    body = served.http.post(f"/libraries/{library['id']}/images", files=files).json()
    assert body["accepted"] == 10 and body["rejected"] == 0

    def indexed():
        return served.http.get(f"/libraries/{library['id']}").json()["states"]["indexed"] == 10

    wait_for(indexed, timeout=60, what="indexing")


def test_a_collage_over_http_and_sse(served: Served, sample_library: str) -> None:
    job = start(served, sample_library)
    first = sse(served, job["urls"]["events"], stop_after=4)
    rest = sse(served, job["urls"]["events"], last_event_id=first[-1][0])
    events = first + rest
    ids = [e[0] for e in events]
    assert ids == sorted(set(ids))  # none twice, in order
    assert [e[0] for e in sse(served, job["urls"]["events"])] == ids  # none missed
    kinds = [e[1] for e in events]
    assert kinds[-1] == "done" and kinds.count("pass") >= 2
    done = served.http.get(job["urls"]["self"]).json()
    assert done["state"] == "succeeded"
    plan = served.http.get(done["urls"]["plan"]).json()
    shape = tuple(plan["size"])
    assert max(shape) == 384
    assert png(served, done["urls"]["result"]).shape == (*shape, 3)
    for _id, kind, data in events:
        if kind == "pass":
            for url in data["urls"].values():
                assert png(served, url).shape == (*shape, 3)
    assert len(plan["tiles"]) >= 10 and plan["metrics"]["tiles"]["distinct_photos"] >= 5


def test_a_killed_worker_mid_job_and_the_job_completes(served: Served,
                                                       sample_library: str) -> None:
    job = start(served, sample_library)

    def running_pass_two():
        state = served.http.get(job["urls"]["self"]).json()
        return state["state"] == "running" and (state["pass_index"] or 0) >= 2

    wait_for(running_pass_two, timeout=120, interval=0.05, what="the second pass")
    # the process running the job (an idle pool process may hold the pool's queue
    # lock: killing it wedges billiard's pool, a known limitation of prefork)
    holder = int(served.http.get(job["urls"]["self"]).json()["worker"].rsplit(":", 1)[1])
    assert holder in served.worker_pool()
    os.kill(holder, signal.SIGKILL)
    events = sse(served, job["urls"]["events"])
    assert events[-1][1] == "done"
    done = served.http.get(job["urls"]["self"]).json()
    assert done["state"] == "succeeded" and done["attempts"] >= 2
    passes = [data["level"] for _id, kind, data in events if kind == "pass"]
    assert passes == sorted(set(passes))


def test_a_dead_worker_is_started_again(served: Served, sample_library: str) -> None:
    masters = [p for p in children(served.process.pid)
               if b"celery" in Path(f"/proc/{p}/cmdline").read_bytes()]
    assert len(masters) == 1
    os.kill(masters[0], signal.SIGKILL)

    def restarted():
        now = [p for p in children(served.process.pid)
               if b"celery" in Path(f"/proc/{p}/cmdline").read_bytes()]
        return now and now != masters

    wait_for(restarted, timeout=30, what="a new worker")
    job = start(served, sample_library)
    events = sse(served, job["urls"]["events"])
    assert events[-1][1] == "done"


def test_ctrl_c_stops_the_service_cleanly(served: Served) -> None:
    served.process.send_signal(signal.SIGINT)
    assert served.process.wait(90) == 0
    assert b"stopping the worker" in served.log.read_bytes()


def test_a_killed_serve_leaves_no_worker_behind(tmp_path) -> None:
    process = start_serve(tmp_path / "data", free_port(), None, sample_library="false")
    try:
        def worker_pids():
            return [p for p in children(process.pid)
                    if b"celery" in Path(f"/proc/{p}/cmdline").read_bytes()]

        worker = wait_for(worker_pids, timeout=60, what="the worker")[0]
        process.kill()
        process.wait(10)
        wait_for(lambda: not Path(f"/proc/{worker}").exists()
                 or b"zombie" in Path(f"/proc/{worker}/status").read_bytes().lower(),
                 timeout=10, what="the worker to die with serve")
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
