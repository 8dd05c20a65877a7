"""Accounts, log-ins, CSRF, tokens, teams, sharing, quotas and the audit log."""

from __future__ import annotations

import json
import logging
import sqlite3
from datetime import UTC, datetime, timedelta
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from backend.db.models import ApiToken
from backend.db.session import create_engine_for, session_factory
from backend.settings import Settings
from tests.integration.api.conftest import (
    PASSWORD,
    as_token,
    jpeg_bytes,
    sign_up,
    token_for,
)
from tests.integration.api.conftest import opened as new_client
from tests.integration.api.test_libraries import error_of


@pytest.fixture
def sqlite_settings(tmp_path: Path) -> Settings:
    from backend.db.migrate import upgrade

    url = f"sqlite:///{tmp_path / 'db.sqlite'}"
    upgrade(url)
    return Settings(data_dir=tmp_path / "data", database_url=url,
                    broker_url=f"sqla+sqlite:///{tmp_path / 'broker.db'}", sample_library=False)


def csrf(client: TestClient) -> dict[str, str]:
    return {"X-CSRF-Token": client.get("/auth/me").json()["csrf_token"]}


def test_the_first_account_is_the_administrator(app) -> None:
    first, second = new_client(app), new_client(app)
    assert first.get("/auth/status").json() == {"has_users": False, "signup": "open"}
    assert sign_up(first, "boss@example.com")["user"]["is_admin"] is True
    assert sign_up(second, "next@example.com")["user"]["is_admin"] is False
    assert first.get("/auth/status").json()["has_users"] is True
    taken = second.post("/auth/signup", json={"email": "BOSS@example.com", "password": PASSWORD})
    assert taken.status_code == 409 and error_of(taken)["code"] == "email_taken"
    weak = second.post("/auth/signup", json={"email": "w@example.com", "password": "short"})
    assert weak.status_code == 422 and error_of(weak)["details"]["field"] == "password"


def test_invite_only_sign_up(settings: Settings, app) -> None:
    settings.signup = "invite"
    owner = new_client(app)
    sign_up(owner, "owner@example.com")  # the first account is always allowed
    refused = new_client(app).post("/auth/signup", json={"email": "x@example.com",
                                                         "password": PASSWORD})
    assert refused.status_code == 403 and error_of(refused)["code"] == "signup_closed"
    team = owner.post("/teams", json={"name": "Crew"}, headers=csrf(owner)).json()
    link = owner.post(f"/teams/{team['id']}/invites", json={"role": "editor"},
                      headers=csrf(owner)).json()["invite"]
    guest = new_client(app)
    joined = sign_up(guest, "guest@example.com", invite=link["token"])
    assert joined["user"]["is_admin"] is False
    me = guest.get("/auth/me").json()
    assert me["teams"] == [{"id": team["id"], "name": "Crew", "role": "editor"}]
    # an invite works once
    again = new_client(app).post("/auth/signup", json={"email": "y@example.com",
                                                       "password": PASSWORD,
                                                       "invite": link["token"]})
    assert again.status_code == 403
    # an invite addressed to an e-mail address lets its holder sign up, then answer it
    owner.post(f"/teams/{team['id']}/invites", json={"email": "Mail@Example.com",
                                                     "role": "viewer"}, headers=csrf(owner))
    addressee = new_client(app)
    sign_up(addressee, "mail@example.com")
    (waiting,) = addressee.get("/invites").json()["items"]
    assert waiting["team"]["id"] == team["id"]
    other = new_client(app).post("/auth/signup", json={"email": "other@example.com",
                                                       "password": PASSWORD})
    assert other.status_code == 403  # still closed to addresses nobody invited


def test_login_logout_and_rate_limits(settings: Settings, app) -> None:
    settings.login_attempts_per_account = 3
    settings.login_attempts_per_address = 5
    sign_up(new_client(app), "me@example.com")
    client = new_client(app)
    ok = client.post("/auth/login", json={"email": "ME@example.com", "password": PASSWORD})
    assert ok.status_code == 200
    cookie = ok.headers["set-cookie"].lower()
    assert "httponly" in cookie and "samesite=lax" in cookie
    assert client.get("/auth/me").json()["user"]["email"] == "me@example.com"
    assert client.post("/auth/logout", headers=csrf(client)).status_code == 204
    assert client.get("/auth/me").status_code == 401
    for _ in range(3):
        wrong = client.post("/auth/login", json={"email": "me@example.com", "password": "nope"})
        assert wrong.status_code == 401 and error_of(wrong)["code"] == "invalid_credentials"
    limited = client.post("/auth/login", json={"email": "me@example.com", "password": PASSWORD})
    assert limited.status_code == 429 and int(limited.headers["retry-after"]) > 0
    # per address: other accounts from the same address are limited too
    for i in range(2):
        client.post("/auth/login", json={"email": f"ghost{i}@example.com", "password": "x"})
    blocked = client.post("/auth/login", json={"email": "other@example.com", "password": "x"})
    assert blocked.status_code == 429


def test_csrf_is_required_with_the_cookie(app) -> None:
    client = new_client(app)
    sign_up(client, "c@example.com")
    refused = client.post("/libraries", json={"name": "No token"})
    assert refused.status_code == 403 and error_of(refused)["code"] == "csrf_failed"
    wrong = client.post("/libraries", json={"name": "Bad"}, headers={"X-CSRF-Token": "x" * 32})
    assert wrong.status_code == 403
    assert client.post("/libraries", json={"name": "Ok"}, headers=csrf(client)).status_code == 201
    assert client.get("/libraries").status_code == 200  # reads need no token
    assert client.get("/libraries").json()["total"] == 1


def test_tokens_revoked_expired_and_read_only(settings: Settings, app) -> None:
    owner = new_client(app)
    sign_up(owner, "t@example.com")
    token = token_for(owner)
    script = as_token(new_client(app), token)
    assert script.get("/libraries").status_code == 200
    listed = owner.get("/tokens").json()["items"]
    assert "token" not in listed[0] or listed[0]["token"] is None
    owner.delete(f"/tokens/{listed[0]['id']}", headers=csrf(owner))
    revoked = script.get("/libraries")
    assert revoked.status_code == 401 and error_of(revoked)["code"] == "invalid_token"
    # expired
    expiring = token_for(owner, expires_in_days=1)
    engine = create_engine_for(settings.resolved_database_url)
    with session_factory(engine)() as session:
        for row in session.query(ApiToken).all():
            row.expires_at = datetime.now(UTC) - timedelta(seconds=1)
        session.commit()
    engine.dispose()
    assert as_token(new_client(app), expiring).get("/libraries").status_code == 401
    # read-only
    reader = as_token(new_client(app), token_for(owner, read_only=True))
    assert reader.get("/libraries").status_code == 200
    denied = reader.post("/libraries", json={"name": "x"})
    assert denied.status_code == 403 and error_of(denied)["code"] == "read_only_token"
    # another user's token id is not found
    other = new_client(app)
    sign_up(other, "o@example.com")
    mine = owner.get("/tokens").json()["items"][0]["id"]
    assert other.delete(f"/tokens/{mine}", headers=csrf(other)).status_code == 404


def test_no_password_or_token_is_stored_or_logged_in_clear(sqlite_settings, caplog) -> None:
    from backend.main import create_app

    app = create_app(sqlite_settings)
    caplog.set_level(logging.DEBUG)
    client = new_client(app)
    secret_password = "a very secret passphrase 42"
    client.post("/auth/signup", json={"email": "s@example.com", "password": secret_password})
    client.post("/auth/login", json={"email": "s@example.com", "password": secret_password})
    token = token_for(client)
    cookie = client.cookies.get("pc_session")
    path = sqlite_settings.resolved_database_url.removeprefix("sqlite:///")
    with sqlite3.connect(path) as db:
        dump = "\n".join(db.iterdump())
    for secret in (secret_password, token, token[4:], cookie):
        assert secret not in dump
        assert secret not in caplog.text
    assert "argon2" in dump  # the password is there, hashed


def test_quotas_refuse_what_would_exceed_them_and_accept_what_fits(settings: Settings,
                                                                   app) -> None:
    admin = new_client(app)
    sign_up(admin, "admin@example.com")
    team = admin.post("/teams", json={"name": "Small"}, headers=csrf(admin)).json()["id"]
    library = admin.post("/libraries", json={"name": "L", "team_id": team},
                         headers=csrf(admin)).json()["id"]
    patched = admin.patch(f"/teams/{team}", json={"max_photos": 3, "max_concurrent_jobs": 1},
                          headers=csrf(admin))
    assert patched.status_code == 200 and patched.json()["quotas"]["max_photos"] == 3
    files = [("files", (f"q{i}.jpg", jpeg_bytes(i), "image/jpeg")) for i in range(4)]
    body = admin.post(f"/libraries/{library}/images", files=files, headers=csrf(admin)).json()
    assert [f["status"] for f in body["files"]] == ["accepted"] * 3 + ["rejected"]
    assert "quota" in body["files"][3]["reason"]
    assert admin.get(f"/teams/{team}").json()["usage"]["photos"] == 3
    # storage: a quota just above what is stored takes nothing more
    stored = admin.get(f"/teams/{team}").json()["usage"]["storage_bytes"]
    admin.patch(f"/teams/{team}", json={"max_photos": 100, "max_storage_bytes": stored + 10},
                headers=csrf(admin))
    more = admin.post(f"/libraries/{library}/images",
                      files=[("files", ("big.jpg", jpeg_bytes(50), "image/jpeg"))],
                      headers=csrf(admin)).json()
    assert more["files"][0]["status"] == "rejected"
    assert "storage quota" in more["files"][0]["reason"]
    # concurrent jobs
    data = {"library_id": library, "params": json.dumps({"size": 256})}
    target = {"target": ("t.jpg", jpeg_bytes(9), "image/jpeg")}
    assert admin.post("/collages", data=data, files=target, headers=csrf(admin)).status_code == 202
    second = admin.post("/collages", data=data, files=target, headers=csrf(admin))
    assert second.status_code == 429 and error_of(second)["code"] == "quota_exceeded"
    # only an administrator sets quotas
    member = new_client(app)
    sign_up(member, "m@example.com")
    owned = member.post("/teams", json={"name": "Mine"}, headers=csrf(member)).json()["id"]
    assert member.patch(f"/teams/{owned}", json={"max_photos": 10 ** 9},
                        headers=csrf(member)).status_code == 403


def test_sharing_roles_leaving_and_the_audit_log(app) -> None:
    sign_up(new_client(app), "root@x.org")  # the administrator is someone else
    a_owner, a_viewer, b_owner, b_member = (new_client(app) for _ in range(4))
    users = {}
    for client, email in ((a_owner, "ao@x.org"), (a_viewer, "av@x.org"), (b_owner, "bo@x.org"),
                          (b_member, "bm@x.org")):
        users[email] = sign_up(client, email)["user"]["id"]
    team_a = a_owner.post("/teams", json={"name": "A"}, headers=csrf(a_owner)).json()["id"]
    team_b = b_owner.post("/teams", json={"name": "B"}, headers=csrf(b_owner)).json()["id"]
    a_owner.post(f"/teams/{team_a}/invites", json={"email": "av@x.org", "role": "viewer"},
                 headers=csrf(a_owner))
    b_owner.post(f"/teams/{team_b}/invites", json={"email": "bm@x.org", "role": "editor"},
                 headers=csrf(b_owner))
    for invitee in (a_viewer, b_member):
        (pending,) = invitee.get("/invites").json()["items"]
        assert invitee.post(f"/invites/{pending['id']}/accept",
                            headers=csrf(invitee)).status_code == 200
    library = a_owner.post("/libraries", json={"name": "Shared", "team_id": team_a},
                           headers=csrf(a_owner)).json()["id"]
    a_owner.post(f"/libraries/{library}/images", headers=csrf(a_owner),
                 files=[("files", (f"s{i}.jpg", jpeg_bytes(i), "image/jpeg")) for i in range(3)])
    assert b_owner.get(f"/libraries/{library}").status_code == 404  # not shared yet
    shared = a_owner.post(f"/libraries/{library}/shares", json={"team_id": team_b},
                          headers=csrf(a_owner))
    assert shared.json()["shared_with"] == [{"id": team_b, "name": "B", "state": "pending"}]
    assert b_owner.get(f"/libraries/{library}").status_code == 404  # an offer, not a share
    assert b_owner.post(f"/teams/{team_b}/shares/{library}/accept",
                        headers=csrf(b_owner)).json()["state"] == "active"
    seen = b_owner.get(f"/libraries/{library}").json()
    assert seen["permissions"] == {"write": False, "share": False, "delete": False}
    upload = b_owner.post(f"/libraries/{library}/images", headers=csrf(b_owner),
                          files=[("files", ("x.jpg", jpeg_bytes(70), "image/jpeg"))])
    assert upload.status_code == 403
    assert a_viewer.post(f"/libraries/{library}/images", headers=csrf(a_viewer),
                         files=[("files", ("y.jpg", jpeg_bytes(71), "image/jpeg"))]
                         ).status_code == 403
    # B's owner makes a collage from A's library: made in B, seen by B's members, not A's
    job = b_owner.post("/collages", headers=csrf(b_owner),
                       data={"library_id": library, "params": json.dumps({"size": 256})},
                       files={"target": ("t.jpg", jpeg_bytes(5), "image/jpeg")}).json()
    assert a_viewer.get(f"/collages/{job['id']}").status_code == 404
    assert b_member.get(f"/collages/{job['id']}").status_code == 200
    assert b_member.get(f"/targets/{job['target_id']}/image").status_code == 200
    assert a_viewer.get(f"/targets/{job['target_id']}/image").status_code == 404
    # roles, transfer, leaving
    assert a_viewer.delete(f"/teams/{team_a}/members/{users['ao@x.org']}",
                           headers=csrf(a_viewer)).status_code == 403
    last = a_owner.delete(f"/teams/{team_a}/members/{users['ao@x.org']}", headers=csrf(a_owner))
    assert last.status_code == 409 and error_of(last)["code"] == "last_owner"
    a_owner.patch(f"/teams/{team_a}/members/{users['av@x.org']}", json={"role": "editor"},
                  headers=csrf(a_owner))
    a_owner.post(f"/teams/{team_a}/transfer", json={"user_id": users["av@x.org"]},
                 headers=csrf(a_owner))
    assert a_owner.get(f"/teams/{team_a}").json()["role"] == "editor"
    assert a_owner.delete(f"/teams/{team_a}/members/{users['ao@x.org']}",
                          headers=csrf(a_owner)).status_code == 204  # leaves
    assert a_owner.get(f"/teams/{team_a}").status_code == 404
    assert a_owner.get(f"/libraries/{library}").status_code == 404
    actions = [e["action"] for e in a_viewer.get(f"/teams/{team_a}/audit").json()["items"]]
    for expected in ("team.created", "member.joined", "library.created", "photos.uploaded",
                     "library.share_offered", "library.share_accepted", "member.role",
                     "team.transferred", "member.left"):
        assert expected in actions, actions
    assert b_member.get(f"/teams/{team_b}/audit").status_code == 403


def test_guessing_ids_of_another_team_finds_nothing(app) -> None:
    sign_up(new_client(app), "root@x.org")  # the administrator is someone else
    mine, theirs = new_client(app), new_client(app)
    sign_up(mine, "mine@x.org")
    sign_up(theirs, "theirs@x.org")
    library = theirs.post("/libraries", json={"name": "Secret"},
                          headers=csrf(theirs)).json()["id"]
    theirs.post(f"/libraries/{library}/images", headers=csrf(theirs),
                files=[("files", (f"z{i}.jpg", jpeg_bytes(90 + i), "image/jpeg"))
                       for i in range(2)])
    image = theirs.get(f"/libraries/{library}/images").json()["items"][0]["id"]
    job = theirs.post("/collages", headers=csrf(theirs),
                      data={"library_id": library, "params": "{}"},
                      files={"target": ("t.jpg", jpeg_bytes(3), "image/jpeg")}).json()
    for url in (f"/libraries/{library}", f"/libraries/{library}/images",
                f"/libraries/{library}/images/{image}/original", f"/collages/{job['id']}",
                f"/collages/{job['id']}/events", f"/collages/{job['id']}/passes/0/collage.png",
                f"/targets/{job['target_id']}/image", "/libraries/does-not-exist"):
        response = mine.get(url)
        assert response.status_code == 404, url
        assert "Secret" not in response.text
    assert mine.get("/libraries").json()["total"] == 0
    assert mine.get("/collages").json()["total"] == 0
    assert mine.get("/targets").json()["total"] == 0
