"""Issue 13's races, as an attacker runs them: parallel requests (threads) against a live
``photocollage serve``, on SQLite and on PostgreSQL, each shown refused.

- 5 sign-ups at once on a fresh install: exactly one becomes the administrator (and 5
  at once with one e-mail address make one account, the others a clear 409);
- 10 single-file uploads at once against ``max_photos = 2``: exactly 2 photos stored;
- 10 uploads at once against a storage quota that holds 3 of them: the quota is never
  exceeded;
- 24 wrong passwords at once, then the right one: at most 5 were checked, the right one
  is refused; 24 wrong passwords at once from one address against the per-address
  limit: at most that many were checked, that address is refused, another is not.

The service runs behind "a reverse proxy" (``PHOTOCOLLAGE_TRUSTED_PROXIES=127.0.0.1``)
so that each attempt can come from the address its ``X-Forwarded-For`` names.
"""

from __future__ import annotations

import os
import signal
import threading
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import httpx
import pytest

from tests.integration.api.conftest import PASSWORD, jpeg_bytes
from tests.integration.workers import free_port, start_serve, wait_serve_up

ACCOUNT_LIMIT = 5
ADDRESS_LIMIT = 8


@dataclass
class Served:
    base: str
    admin: httpx.Client  # the administrator's API token
    signups: list[httpx.Response] = field(default_factory=list)

    def client(self, **kwargs) -> httpx.Client:
        return httpx.Client(base_url=self.base, timeout=60,
                            limits=httpx.Limits(max_connections=40), **kwargs)


def at_once(count: int, call: Callable[[int], httpx.Response]) -> list[httpx.Response]:
    """``call(i)`` for i in range(count), on ``count`` threads released together."""
    barrier = threading.Barrier(count)

    def run(i: int) -> httpx.Response:
        barrier.wait()
        return call(i)

    with ThreadPoolExecutor(max_workers=count) as pool:
        return list(pool.map(run, range(count)))


def _signup(http: httpx.Client, i: int) -> httpx.Response:
    return http.post("/auth/signup", json={"email": f"racer{i}@example.com",
                                           "password": PASSWORD, "name": f"Racer {i}"})


@pytest.fixture(scope="module", params=["sqlite", pytest.param("postgres",
                                                               marks=pytest.mark.postgres)])
def served(request: pytest.FixtureRequest, tmp_path_factory) -> Iterator[Served]:
    """A fresh install; its first visitors are five sign-ups at once (see the first test)."""
    tmp = tmp_path_factory.mktemp(f"races-{request.param}")
    extra = {}
    if request.param == "postgres":
        from tests.integration.conftest import throwaway_schema

        schema = throwaway_schema(request.getfixturevalue("database_url"))
        extra["database_url"] = schema.__enter__()
        request.addfinalizer(lambda: schema.__exit__(None, None, None))
    port = free_port()
    log = tmp / "serve.log"
    process = start_serve(tmp / "data", port, log, sample_library="false",
                          worker_concurrency="1", trusted_proxies="127.0.0.1",
                          login_attempts_per_account=str(ACCOUNT_LIMIT),
                          login_attempts_per_address=str(ADDRESS_LIMIT), **extra)
    base = f"http://127.0.0.1:{port}"
    try:
        _wait_up(process, base, log)
        with httpx.Client(base_url=base, timeout=60) as http:
            signups = at_once(5, lambda i: _signup(http, i))
        yield _with_admin(base, signups)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait(10)


def _wait_up(process, base: str, log: Path) -> None:
    wait_serve_up(process, base, log)


def _with_admin(base: str, signups: list[httpx.Response]) -> Served:
    """Served, speaking as the administrator (whichever sign-up became it) by token."""
    winners = [r for r in signups if r.status_code == 201 and r.json()["user"]["is_admin"]]
    admin = httpx.Client(base_url=base, timeout=60)
    if winners:
        answer = winners[0]
        admin.cookies.set("pc_session", answer.cookies["pc_session"])
        token = admin.post("/tokens", json={"name": "races"},
                           headers={"X-CSRF-Token": answer.json()["csrf_token"]})
        assert token.status_code == 201, token.text
        admin.cookies.clear()
        admin.headers["Authorization"] = f"Bearer {token.json()['token']}"
    return Served(base, admin, signups)


def test_five_sign_ups_at_once_on_a_fresh_install_make_exactly_one_administrator(
        served: Served) -> None:
    assert [r.status_code for r in served.signups] == [201] * 5, [r.text for r in
                                                                  served.signups]
    admins = [r.json()["user"]["email"] for r in served.signups if r.json()["user"]["is_admin"]]
    assert len(admins) == 1, admins
    me = served.admin.get("/auth/me").json()["user"]
    assert me["is_admin"] and me["email"] == admins[0]


def _team_library(served: Served, name: str, **quotas: int) -> tuple[str, str]:
    team = served.admin.post("/teams", json={"name": name})
    assert team.status_code == 201, team.text
    team_id = team.json()["id"]
    assert served.admin.patch(f"/teams/{team_id}", json=quotas).status_code == 200
    library = served.admin.post("/libraries", json={"name": name, "team_id": team_id})
    assert library.status_code == 201, library.text
    return team_id, library.json()["id"]


def _upload_each(served: Served, library: str, images: list[bytes]) -> list[httpx.Response]:
    with served.client(headers=served.admin.headers) as http:
        return at_once(len(images), lambda i: http.post(
            f"/libraries/{library}/images",
            files=[("files", (f"race{i}.jpg", images[i], "image/jpeg"))]))


def test_ten_uploads_at_once_store_exactly_the_photo_quota(served: Served) -> None:
    team, library = _team_library(served, "Two photos", max_photos=2)
    answers = _upload_each(served, library, [jpeg_bytes(100 + i) for i in range(10)])
    assert all(a.status_code == 200 for a in answers), [a.text for a in answers]
    accepted = sum(a.json()["accepted"] for a in answers)
    reasons = {f["reason"] for a in answers for f in a.json()["files"] if f["reason"]}
    assert accepted == 2
    assert reasons == {"the team's photo quota of 2 photos is used up"}
    assert served.admin.get(f"/libraries/{library}/images").json()["total"] == 2
    assert served.admin.get(f"/teams/{team}").json()["usage"]["photos"] == 2


def test_ten_uploads_at_once_never_exceed_the_storage_quota(served: Served) -> None:
    images = [jpeg_bytes(200 + i, size=(160, 200)) for i in range(10)]
    quota = 3 * max(map(len, images))  # room for 3 of them, at least, never for 10
    assert sum(map(len, images)) > quota
    team, library = _team_library(served, "Three photos' bytes", max_storage_bytes=quota)
    answers = _upload_each(served, library, images)
    assert all(a.status_code == 200 for a in answers), [a.text for a in answers]
    stored = served.admin.get(f"/teams/{team}").json()["usage"]["storage_bytes"]
    accepted = sum(a.json()["accepted"] for a in answers)
    assert stored <= quota
    assert 3 <= accepted < 10
    assert stored == sum(len(images[i]) for i, a in enumerate(answers) if a.json()["accepted"])


def _login(http: httpx.Client, email: str, password: str, address: str) -> httpx.Response:
    return http.post("/auth/login", json={"email": email, "password": password},
                     headers={"X-Forwarded-For": address})


def test_wrong_passwords_at_once_cannot_pass_the_account_limit(served: Served) -> None:
    with served.client() as http:
        assert _signup(http, 100).status_code == 201
        email = "racer100@example.com"
        # each from its own address: only the account's limit applies
        wrong = at_once(24, lambda i: _login(http, email, f"guess number {i}",
                                             f"198.51.100.{i + 1}"))
        codes = [r.status_code for r in wrong]
        assert set(codes) <= {401, 429} and codes.count(401) <= ACCOUNT_LIMIT, codes
        right = _login(http, email, PASSWORD, "198.51.100.200")
    assert right.status_code == 429, right.text
    assert right.headers.get("retry-after")


def test_wrong_passwords_at_once_from_one_address_cannot_pass_its_limit(
        served: Served) -> None:
    with served.client() as http:
        assert _signup(http, 101).status_code == 201
        wrong = at_once(24, lambda i: _login(http, f"ghost{i}@example.com", "whatever it is",
                                             "203.0.113.9"))
        codes = [r.status_code for r in wrong]
        assert set(codes) <= {401, 429} and codes.count(401) <= ADDRESS_LIMIT, codes
        refused = _login(http, "racer101@example.com", PASSWORD, "203.0.113.9")
        elsewhere = _login(http, "racer101@example.com", PASSWORD, "203.0.113.10")
    assert refused.status_code == 429, refused.text
    assert elsewhere.status_code == 200, elsewhere.text


def test_sign_ups_at_once_with_one_address_make_one_account(served: Served) -> None:
    with served.client() as http:
        answers = at_once(5, lambda i: http.post("/auth/signup", json={
            "email": "twin@example.com", "password": PASSWORD, "name": f"Twin {i}"}))
    codes = sorted(a.status_code for a in answers)
    assert codes == [201, 409, 409, 409, 409], [a.text for a in answers]
    assert {a.json()["error"]["code"] for a in answers if a.status_code == 409} == {
        "email_taken"}
