"""Faults against the real services: Redis restarted under running and queued jobs,
the API restarted under a connected SSE client.

The broker is a ``redis-server`` of this module's own, on a free port, so that it
can be killed and started again without touching the machine's Redis; the
database is PostgreSQL (a throwaway schema); API (``photocollage api``, with its
reconciler) and worker (``photocollage worker``) are subprocesses, as scaled out.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from backend.db.migrate import upgrade
from tests.integration.api.conftest import PASSWORD
from tests.integration.test_worker import pass_events, start_job, wait_finished
from tests.integration.workers import CeleryWorker, free_port, iter_sse, wait_for
from worker.engine.cli import demo_library

pytestmark = [pytest.mark.redis, pytest.mark.postgres]


class RedisServer:
    """A throwaway ``redis-server`` (nothing on disk: a restart forgets every queue)."""

    def __init__(self, workdir: Path) -> None:
        self.port = free_port()
        self.workdir = workdir
        self.process: subprocess.Popen | None = None

    @property
    def url(self) -> str:
        return f"redis://127.0.0.1:{self.port}/0"

    def start(self) -> None:
        self.process = subprocess.Popen(
            ["redis-server", "--port", str(self.port), "--bind", "127.0.0.1", "--save", "",
             "--appendonly", "no", "--dir", str(self.workdir)],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        import redis

        client = redis.Redis.from_url(self.url)

        def answers() -> bool:
            try:
                return bool(client.ping())
            except redis.RedisError:
                return False

        wait_for(answers, timeout=20, what="redis-server")
        client.close()

    def kill(self) -> None:
        if self.process is not None:
            self.process.kill()
            self.process.wait(10)


class ApiServer:
    """``photocollage api`` in a subprocess that can be stopped and started again."""

    def __init__(self, env: dict[str, str], log: Path) -> None:
        self.env, self.log = env, log
        self.port = free_port()
        self.process: subprocess.Popen | None = None

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def start(self) -> None:
        with open(self.log, "ab") as out:
            self.process = subprocess.Popen(
                [sys.executable, "-m", "worker.cli", "api", "--port", str(self.port)],
                env=self.env, stdout=out, stderr=subprocess.STDOUT, start_new_session=True)

        def healthy() -> bool:
            try:
                return httpx.get(f"{self.url}/health", timeout=2).status_code == 200
            except httpx.TransportError:
                return False

        wait_for(healthy, timeout=60, what="the API")

    def stop(self, sig: int = signal.SIGTERM) -> float:
        """Stop it with ``sig``; the seconds it took to exit."""
        began = time.monotonic()
        if self.process is not None and self.process.poll() is None:
            self.process.send_signal(sig)
            try:
                self.process.wait(30)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(10)
                raise
        return time.monotonic() - began


@pytest.fixture(scope="module")
def stack(tmp_path_factory, database_url: str) -> Iterator[dict]:
    from tests.integration.conftest import throwaway_schema

    if shutil.which("redis-server") is None:
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail("redis-server is not installed", pytrace=False)
        pytest.skip("redis-server is not installed")
    tmp = tmp_path_factory.mktemp("faults")
    redis_server = RedisServer(tmp)
    redis_server.start()
    with throwaway_schema(database_url) as url:
        upgrade(url)
        env = {k: v for k, v in os.environ.items() if not k.startswith("PHOTOCOLLAGE_")}
        env.update({
            "PHOTOCOLLAGE_DATA_DIR": str(tmp / "data"), "PHOTOCOLLAGE_DATABASE_URL": url,
            "PHOTOCOLLAGE_BROKER_URL": redis_server.url, "PHOTOCOLLAGE_SAMPLE_LIBRARY": "false",
            "PHOTOCOLLAGE_JOB_LEASE_SECONDS": "4", "PHOTOCOLLAGE_RECONCILE_SECONDS": "1",
            "PHOTOCOLLAGE_REQUEUE_AFTER_SECONDS": "3", "PHOTOCOLLAGE_QUOTA_JOBS": "10",
            "PHOTOCOLLAGE_SHUTDOWN_GRACE_SECONDS": "1",
        })
        api = ApiServer(env, tmp / "api.log")
        worker = CeleryWorker(env, tmp / "worker.log")
        try:
            api.start()
            worker.wait_ready()
            with httpx.Client(base_url=api.url, timeout=30) as client:
                signed = client.post("/auth/signup", json={
                    "email": "faults@example.com", "password": PASSWORD, "name": "faults"})
                assert signed.status_code == 201, signed.text
                token = client.post("/tokens", json={"name": "faults"}, headers={
                    "X-CSRF-Token": signed.json()["csrf_token"]}).json()["token"]
                client.cookies.clear()
                client.headers["Authorization"] = f"Bearer {token}"
                library = _indexed_library(client, tmp / "photos")
                yield {"api": api, "client": client, "redis": redis_server,
                       "library": library, "worker": worker, "tmp": tmp}
        finally:
            worker.stop()
            api.stop()
            redis_server.kill()


def _indexed_library(client: httpx.Client, folder: Path) -> str:
    library = client.post("/libraries", json={"name": "Faults"}).json()["id"]
    files = [("files", (name, path.read_bytes(), "image/jpeg"))
             for name, path in sorted(demo_library(folder).items())]
    assert client.post(f"/libraries/{library}/images", files=files).status_code == 200

    def indexed():
        states = client.get(f"/libraries/{library}").json()["states"]
        return states["pending"] == 0

    wait_for(indexed, timeout=120, what="indexing")
    return library


def test_no_job_is_lost_when_redis_restarts(stack) -> None:
    """Two jobs running and one queued when Redis dies (its queues with it): the
    worker reconnects, the running jobs finish, the reconciler re-sends the queued
    one; every pass of every job is published exactly once."""
    client, redis_server = stack["client"], stack["redis"]
    ids = [start_job(client, stack["library"], seed=seed)["id"] for seed in (1, 2, 3)]

    def running():
        return any(client.get(f"/collages/{i}").json()["state"] == "running" for i in ids)

    wait_for(running, timeout=60, interval=0.05, what="a running job")
    redis_server.kill()
    time.sleep(1.0)
    redis_server.start()
    for job_id in ids:
        done = wait_finished(client, job_id, timeout=240)
        assert done["state"] == "succeeded", done["error"]
        levels = [p["level"] for p in pass_events(client, job_id)]
        assert levels == sorted(set(levels)) == [p["level"] for p in done["passes"]]
    assert stack["worker"].process.poll() is None  # it rode out the outage


def test_an_sse_client_resumes_after_an_api_restart_with_every_event_once(stack) -> None:
    client, api = stack["client"], stack["api"]
    job = start_job(client, stack["library"], seed=7, size=768, levels=4)
    url = f"/collages/{job['id']}/events"
    received: list[tuple[int, str, dict]] = []
    with client.stream("GET", url) as response:
        assert response.status_code == 200
        stream = iter_sse(response.iter_lines())
        for event in stream:
            received.append(event)
            if event[1] == "pass":
                break  # the job is under way: restart the API under the open stream
        took = api.stop(signal.SIGTERM)
        with contextlib.suppress(httpx.HTTPError):  # the connection drops (as a browser sees)
            received.extend(stream)
    # the stream is closed after the shutdown grace (1 s here), not held open
    assert took < 8, f"the API took {took:.1f} s to stop with an SSE client connected"
    assert received and received[-1][1] not in ("done", "failed", "cancelled")
    api.start()
    resumed = received[-1][0]
    with client.stream("GET", url, headers={"Last-Event-ID": str(resumed)}) as response:
        received += list(iter_sse(response.iter_lines()))
    assert received[-1][1] == "done", received[-1]
    ids = [event_id for event_id, _, _ in received]
    assert ids == sorted(set(ids)), "an event came twice or out of order"
    with client.stream("GET", url) as response:
        everything = list(iter_sse(response.iter_lines()))
    assert [e[0] for e in everything] == ids, "an event was lost"
    assert [e[1] for e in everything].count("pass") == 4
