"""The concurrent-jobs quota and print renders against a live ``photocollage serve``,
on SQLite and on PostgreSQL (issue 13, findings 2 and 4).

Requests go in parallel from threads through real HTTP, released at once by a
barrier: the quota must hold (exactly as many jobs as it allows), two asks for one
print size must make one render, and print renders are refused to read-only
tokens and viewers, counted in the quota, and never started by a GET.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
from collections import Counter
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import httpx
import pytest

from tests.integration.api.conftest import PASSWORD, jpeg_bytes
from tests.integration.workers import free_port, start_serve, wait_for, wait_serve_up

QUOTA = 4
PARALLEL = 10
#: A job that runs a while (the burst must not see one finish and free its slot).
LONG_JOB = {"size": 512, "levels": 3}
QUICK_JOB = {"size": 200, "levels": 1}


class Live:
    """A running ``photocollage serve`` and its administrator's API token."""

    def __init__(self, base: str, token: str, db: str) -> None:
        self.base, self.token, self.db = base, token, db
        self.http = self.client(token)
        self._target_id: str | None = None

    def client(self, token: str | None) -> httpx.Client:
        headers = {"Authorization": f"Bearer {token}"} if token else {}
        return httpx.Client(base_url=self.base, timeout=60, headers=headers)

    def account(self, email: str) -> str:
        """A new (non-administrator) account; its API token."""
        with self.client(None) as http:
            answer = http.post("/auth/signup", json={"email": email, "password": PASSWORD})
            assert answer.status_code == 201, answer.text
            made = http.post("/tokens", json={"name": "tests"},
                             headers={"X-CSRF-Token": answer.json()["csrf_token"]})
            assert made.status_code == 201, made.text
            return made.json()["token"]

    def team_library(self, name: str, *, quota: int, photos: int = 8) -> tuple[str, str]:
        """(team, library) with ``photos`` uploaded and the team's job quota set."""
        team = self.http.post("/teams", json={"name": name}).json()["id"]
        assert self.http.patch(f"/teams/{team}",
                               json={"max_concurrent_jobs": quota}).status_code == 200
        library = self.http.post("/libraries", json={"name": name, "team_id": team}).json()
        files = [("files", (f"p{i}.jpg", jpeg_bytes(i + 7 * len(name), (192, 256)),
                            "image/jpeg")) for i in range(photos)]
        body = self.http.post(f"/libraries/{library['id']}/images", files=files).json()
        assert body["accepted"] == photos, body
        return team, library["id"]

    def target(self) -> str:
        """The one target of these tests: 201 the first time, then 200 with the same id (the
        same bytes uploaded again answer the earlier target)."""
        answer = self.http.post("/targets", files={"file": ("t.jpg", jpeg_bytes(99, (240, 320)),
                                                            "image/jpeg")})
        assert answer.status_code in (200, 201), answer.text
        if answer.status_code == 200 and self._target_id is not None:
            assert answer.json()["id"] == self._target_id, answer.text
        self._target_id = answer.json()["id"]
        return self._target_id

    def wait_indexed(self, library: str, count: int) -> None:
        def indexed() -> bool:
            return self.http.get(f"/libraries/{library}").json()["states"]["indexed"] == count

        wait_for(indexed, timeout=120, what="indexing")


def at_once(calls: list) -> list[httpx.Response]:
    """Run the ``calls`` (no-argument functions) in threads, released together."""
    barrier = threading.Barrier(len(calls))

    def run(call):
        barrier.wait()
        return call()

    with ThreadPoolExecutor(len(calls)) as pool:
        return list(pool.map(run, calls))


@contextlib.contextmanager
def serving(data: Path, db: str, **env: str) -> Iterator[Live]:
    port = free_port()
    log = data.parent / f"serve-{db}.log"
    process = start_serve(data, port, log, job_lease_seconds="4", sample_library="false",
                          **env)
    base = f"http://127.0.0.1:{port}"

    try:
        wait_serve_up(process, base, log)
        live = Live(base, "", db)
        live = Live(base, live.account("admin@example.com"), db)  # the first: administrator
        yield live
        live.http.close()
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)


@pytest.fixture(scope="module",
                params=["sqlite", pytest.param("postgres", marks=pytest.mark.postgres)])
def live(request, tmp_path_factory) -> Iterator[Live]:
    tmp = tmp_path_factory.mktemp(f"live-{request.param}")
    if request.param == "sqlite":
        with serving(tmp / "data", "sqlite") as served:
            yield served
        return
    from tests.integration.conftest import throwaway_schema

    with (throwaway_schema(request.getfixturevalue("database_url")) as url,
          serving(tmp / "data", "postgres", database_url=url) as served):
        yield served


def test_parallel_collages_against_a_quota_of_4_accept_exactly_4(live: Live) -> None:
    _team, library = live.team_library("Race", quota=QUOTA)
    target = live.target()
    body = {"library_id": library, "target_id": target, "params": LONG_JOB}
    clients = [live.client(live.token) for _ in range(PARALLEL)]
    try:
        answers = at_once([lambda c=c: c.post("/collages", json=body) for c in clients])
    finally:
        for c in clients:
            c.close()
    codes = Counter(a.status_code for a in answers)
    assert codes == {202: QUOTA, 429: PARALLEL - QUOTA}, [a.text[:200] for a in answers]
    refused = [a.json()["error"] for a in answers if a.status_code == 429]
    assert {e["code"] for e in refused} == {"quota_exceeded"}
    listed = live.http.get("/collages", params={"library_id": library}).json()
    assert listed["total"] == QUOTA
    for job in listed["items"]:  # free the worker for the next tests
        live.http.post(job["urls"]["cancel"])


@pytest.fixture(scope="module")
def finished(live: Live) -> dict:
    """A finished collage of a team library (quota 2); a viewer's and a read-only token."""
    team, library = live.team_library("Prints", quota=2, photos=6)
    live.wait_indexed(library, 6)
    answer = live.http.post("/collages", json={"library_id": library, "target_id": live.target(),
                                               "seed": 1, "params": QUICK_JOB})
    assert answer.status_code == 202, answer.text
    job = answer.json()

    def done() -> dict | None:
        state = live.http.get(job["urls"]["self"]).json()
        assert state["state"] not in ("failed", "cancelled"), state
        return state if state["state"] == "succeeded" else None

    job = wait_for(done, timeout=240, interval=0.5, what="the collage")
    viewer = live.account(f"viewer-{live.db}@example.com")
    link = live.http.post(f"/teams/{team}/invites", json={"role": "viewer"}).json()
    with live.client(viewer) as http:
        accepted = http.post("/invites/accept", json={"token": link["invite"]["token"]})
        assert accepted.status_code == 200, accepted.text
    read_only = live.http.post("/tokens", json={"name": "ro", "read_only": True})
    assert read_only.status_code == 201, read_only.text
    plan = live.http.get(job["urls"]["plan"]).json()
    return {"job": job, "team": team, "library": library, "viewer": viewer,
            "read_only": read_only.json()["token"], "own": max(plan["size"]),
            "prints": f"/collages/{job['id']}/prints"}


def _items(live: Live, prints: str) -> dict[int, dict]:
    return {p["size"]: p for p in live.http.get(prints).json()["items"]}


def _wait_print(live: Live, prints: str, size: int) -> dict:
    def done() -> dict | None:
        row = _items(live, prints)[size]
        assert row["state"] != "failed", row
        return row if row["state"] == "succeeded" else None

    return wait_for(done, timeout=240, interval=0.5, what=f"the {size} px print")


def test_a_get_never_renders_and_sizes_come_from_a_fixed_set(live: Live, finished) -> None:
    prints = finished["prints"]
    listed = live.http.get(prints).json()
    assert listed["sizes"] == sorted({finished["own"], 4000, 8000, 12000, 16000})
    for size in (4000, 16000):
        missing = live.http.get(f"{prints}/{size}.png")
        assert missing.status_code == 404 and missing.json()["error"]["code"] == "print_not_found"
    for size in (5000, 256, 10**6, 0):
        refused = live.http.post(prints, json={"size": size})
        assert refused.status_code == 422, refused.text
    assert live.http.get(prints).json()["items"] == []  # nothing of all that started a job


def test_read_only_tokens_and_viewers_may_not_ask_for_a_print(live: Live, finished) -> None:
    prints, body = finished["prints"], {"json": {"size": 4000}}
    with live.client(finished["read_only"]) as http:
        refused = http.post(prints, **body)
        assert refused.status_code == 403
        assert refused.json()["error"]["code"] == "read_only_token"
        assert http.get(prints).status_code == 200  # reading is fine
    with live.client(finished["viewer"]) as http:
        refused = http.post(prints, **body)
        assert refused.status_code == 403 and refused.json()["error"]["code"] == "forbidden"
        assert http.get(prints).status_code == 200
    assert live.http.get(prints).json()["items"] == []


def test_two_asks_for_one_size_at_once_make_one_render(live: Live, finished) -> None:
    prints, own = finished["prints"], finished["own"]
    clients = [live.client(live.token) for _ in range(2)]
    try:
        answers = at_once([lambda c=c: c.post(prints, json={"size": own}) for c in clients])
    finally:
        for c in clients:
            c.close()
    assert sorted(a.status_code for a in answers) == [200, 202], [a.text for a in answers]
    assert answers[0].json()["id"] == answers[1].json()["id"]
    done = _wait_print(live, prints, own)
    assert done["attempts"] == 1 and done["percent"] == 100.0
    again = live.http.post(prints, json={"size": own})  # answered from the finished render
    assert again.status_code == 200 and again.json()["finished_at"] == done["finished_at"]
    assert list(_items(live, prints)) == [own]
    file = live.http.get(done["urls"]["file"])
    assert file.status_code == 200 and file.headers["content-type"] == "image/png"
    assert file.content[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_print_takes_a_slot_of_the_concurrent_jobs_quota(live: Live, finished) -> None:
    prints = finished["prints"]
    assert live.http.patch(f"/teams/{finished['team']}",
                           json={"max_concurrent_jobs": 1}).status_code == 200
    body = {"library_id": finished["library"], "target_id": finished["job"]["target_id"],
            "params": QUICK_JOB}
    try:
        started = live.http.post(prints, json={"size": 4000})
        assert started.status_code == 202, started.text
        full = live.http.post("/collages", json=body)  # while the print renders
        assert full.status_code == 429 and full.json()["error"]["code"] == "quota_exceeded"
        _wait_print(live, prints, 4000)
        freed = live.http.post("/collages", json=body)  # its slot is free again
        assert freed.status_code == 202, freed.text
        live.http.post(freed.json()["urls"]["cancel"])
    finally:
        live.http.patch(f"/teams/{finished['team']}", json={"max_concurrent_jobs": 2})
