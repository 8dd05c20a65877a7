"""Housekeeping through the REST API (SQLite and PostgreSQL): deleting collages and
targets (who may, what happens to a running job and to the files), the same target
uploaded twice, and the history's filters (workspace, text)."""

from __future__ import annotations

import json

import numpy as np
from fastapi.testclient import TestClient

from backend.db.models import Collage, CollagePass, CollageState, PrintJob
from backend.db.session import create_engine_for, session_factory
from backend.settings import Settings
from backend.storage import LocalStorage
from tests.integration.api.conftest import (
    as_token,
    jpeg_bytes,
    opened,
    png_bytes,
    sign_up,
    token_for,
)
from tests.integration.api.test_access import accept_invite_to
from tests.integration.api.test_libraries import error_of

TARGET = jpeg_bytes(99, (120, 160))


def _collage(client: TestClient, library_id: str, target: bytes = TARGET,
             name: str = "cat.jpg") -> dict:
    response = client.post("/collages", data={"library_id": library_id,
                                              "params": json.dumps({"size": 256})},
                           files={"target": (name, target, "image/jpeg")})
    assert response.status_code == 202, response.text
    return response.json()


def _set_state(settings: Settings, collage_id: str, state: CollageState,
               files: bool = False) -> dict[str, str]:
    """Move a job to ``state`` in the database; with ``files``, give it stored result
    files (a pass, a print) as a finished job has. Returns the keys it got."""
    storage = LocalStorage(settings.storage_dir)
    engine = create_engine_for(settings.resolved_database_url)
    keys: dict[str, str] = {}
    with session_factory(engine)() as session:
        job = session.get(Collage, collage_id)
        job.state = state
        if files:
            seed = int(collage_id.replace("-", "")[:8], 16)
            pixels = np.random.default_rng(seed).integers(0, 256, (8, 12, 3), np.uint8)
            keys["result"] = job.result_key = storage.put_bytes(png_bytes(pixels), suffix=".png")
            keys["plan"] = job.plan_key = storage.put_bytes(b'{"size": [8, 12]}', suffix=".json")
            keys["pass"] = storage.put_bytes(png_bytes(pixels[::-1].copy()), suffix=".png")
            session.add(CollagePass(collage_id=collage_id, level=0, image_key=keys["pass"],
                                    error_map_key=keys["pass"], metrics={}))
            keys["print"] = storage.put_bytes(png_bytes(pixels[:, ::-1].copy()), suffix=".png")
            session.add(PrintJob(collage_id=collage_id, size=12, state=CollageState.SUCCEEDED,
                                 result_key=keys["print"]))
        session.commit()
    engine.dispose()
    return keys


def test_delete_a_finished_collage_removes_its_rows_and_files(
        client: TestClient, settings: Settings, photos_uploaded: str) -> None:
    job = _collage(client, photos_uploaded)
    keys = _set_state(settings, job["id"], CollageState.SUCCEEDED, files=True)
    storage = LocalStorage(settings.storage_dir)
    assert all(storage.exists(k) for k in keys.values())
    response = client.delete(f"/collages/{job['id']}")
    assert response.status_code == 204
    assert client.get(f"/collages/{job['id']}").status_code == 404
    assert client.get("/collages").json()["total"] == 0
    assert not any(storage.exists(k) for k in keys.values())
    # the target stays, with its file: it is the target's too
    target = client.get(f"/targets/{job['target_id']}")
    assert target.status_code == 200
    assert client.get(target.json()["url"]).status_code == 200
    assert client.delete(f"/collages/{job['id']}").status_code == 404


def test_a_file_another_collage_shares_is_kept(client: TestClient, settings: Settings,
                                              photos_uploaded: str) -> None:
    first, second = _collage(client, photos_uploaded), _collage(client, photos_uploaded)
    keys = _set_state(settings, first["id"], CollageState.SUCCEEDED, files=True)
    engine = create_engine_for(settings.resolved_database_url)
    with session_factory(engine)() as session:  # a rerun that made the same image
        job = session.get(Collage, second["id"])
        job.state, job.result_key = CollageState.SUCCEEDED, keys["result"]
        session.commit()
    engine.dispose()
    assert client.delete(f"/collages/{first['id']}").status_code == 204
    storage = LocalStorage(settings.storage_dir)
    assert storage.exists(keys["result"]) and not storage.exists(keys["pass"])
    assert client.get(f"/collages/{second['id']}/result.png").status_code == 200


def test_a_queued_collage_is_deleted_a_running_one_refused(
        client: TestClient, settings: Settings, photos_uploaded: str) -> None:
    queued = _collage(client, photos_uploaded)
    assert client.delete(f"/collages/{queued['id']}").status_code == 204
    running = _collage(client, photos_uploaded)
    _set_state(settings, running["id"], CollageState.RUNNING)
    response = client.delete(f"/collages/{running['id']}")
    assert response.status_code == 409
    error = error_of(response)
    assert error["code"] == "collage_running" and "cancel it first" in error["message"]
    assert client.get(f"/collages/{running['id']}").status_code == 200
    _set_state(settings, running["id"], CollageState.CANCELLED)
    assert client.delete(f"/collages/{running['id']}").status_code == 204


def test_a_read_only_token_and_a_stranger_may_not_delete(
        app, client: TestClient, photos_uploaded: str) -> None:
    job = _collage(client, photos_uploaded)
    with TestClient(app) as alice_web:
        alice_web.post("/auth/login", json={"email": "alice@example.com",
                                            "password": "correct horse battery"})
        reader = as_token(TestClient(app), token_for(alice_web, read_only=True))
    for path in (f"/collages/{job['id']}", f"/targets/{job['target_id']}"):
        response = reader.delete(path)
        assert response.status_code == 403 and error_of(response)["code"] == "read_only_token"
    with TestClient(app) as stranger:
        sign_up(stranger, "mallory@example.com")
        stranger = as_token(stranger, token_for(stranger))
        assert stranger.delete(f"/collages/{job['id']}").status_code == 404
        assert stranger.delete(f"/targets/{job['target_id']}").status_code == 404
    assert client.get(f"/collages/{job['id']}").status_code == 200


def _team_with_viewer(app, client: TestClient) -> tuple[str, TestClient]:
    """A team of alice's (the ``client``) with bob as its viewer (by token)."""
    bob = opened(app)
    sign_up(bob, "bob@example.com")
    bob = as_token(bob, token_for(bob))
    team = client.post("/teams", json={"name": "Family"}).json()["id"]
    invite = client.post(f"/teams/{team}/invites", json={"email": "bob@example.com",
                                                         "role": "viewer"})
    assert invite.status_code == 201, invite.text
    accept_invite_to(bob, team)
    return team, bob


def test_a_team_viewer_sees_but_may_not_delete(app, client: TestClient,
                                               settings: Settings) -> None:
    team, bob = _team_with_viewer(app, client)
    library = client.post("/libraries", json={"name": "Team lib", "team_id": team}).json()["id"]
    files = [("files", (f"p{i}.jpg", jpeg_bytes(i), "image/jpeg")) for i in range(3)]
    client.post(f"/libraries/{library}/images", files=files)
    job = _collage(client, library)
    alice = client.get("/auth/me").json()["user"]["id"]
    seen = bob.get(f"/collages/{job['id']}")
    assert seen.status_code == 200
    # what the page needs to offer Delete only to who may: the maker and the team
    assert (seen.json()["created_by"], seen.json()["team_id"]) == (alice, team)
    assert bob.get(f"/targets/{job['target_id']}").status_code == 200
    for path in (f"/collages/{job['id']}", f"/targets/{job['target_id']}"):
        response = bob.delete(path)
        assert response.status_code == 403 and error_of(response)["code"] == "forbidden"
    bob.__exit__(None, None, None)


def test_deleting_a_target_keeps_its_collages_whole(
        client: TestClient, settings: Settings, photos_uploaded: str) -> None:
    job = _collage(client, photos_uploaded)
    _set_state(settings, job["id"], CollageState.SUCCEEDED, files=True)
    before = client.get(job["urls"]["target"])
    assert before.status_code == 200
    assert client.delete(f"/targets/{job['target_id']}").status_code == 204
    assert client.get(f"/targets/{job['target_id']}").status_code == 404
    assert client.get("/targets").json()["total"] == 0
    after = client.get(f"/collages/{job['id']}").json()
    assert after["target_id"] is None and after["urls"]["target"] == job["urls"]["target"]
    shown = client.get(after["urls"]["target"])  # the collage's own copy, the same bytes
    assert shown.status_code == 200 and shown.content == before.content == TARGET
    # a rerun needs the target: refused in words
    rerun = client.post(f"/collages/{job['id']}/rerun", json={"params": {"levels": 2}})
    assert rerun.status_code == 404 and error_of(rerun)["code"] == "target_not_found"
    # once the last collage goes, so does the file
    storage = LocalStorage(settings.storage_dir)
    engine = create_engine_for(settings.resolved_database_url)
    with session_factory(engine)() as session:
        key = session.get(Collage, job["id"]).target_key
    engine.dispose()
    assert storage.exists(key)
    assert client.delete(f"/collages/{job['id']}").status_code == 204
    assert not storage.exists(key)


def test_the_same_target_uploaded_again_is_the_same_target(
        client: TestClient, photos_uploaded: str) -> None:
    first = client.post("/targets", files={"file": ("cat.jpg", TARGET, "image/jpeg")})
    assert first.status_code == 201 and first.json()["name"] == "cat.jpg"
    again = client.post("/targets", files={"file": ("copy of cat.jpg", TARGET, "image/jpeg")})
    assert again.status_code == 200 and again.json() == first.json()
    # and through a collage's upload
    job = _collage(client, photos_uploaded, name="cat-again.jpg")
    assert job["target_id"] == first.json()["id"]
    assert client.get("/targets").json()["total"] == 1
    other = client.post("/targets", files={"file": ("dog.jpg", jpeg_bytes(7), "image/jpeg")})
    assert other.status_code == 201 and client.get("/targets").json()["total"] == 2


def test_someone_elses_same_target_is_not_shared(app, client: TestClient) -> None:
    mine = client.post("/targets", files={"file": ("cat.jpg", TARGET, "image/jpeg")}).json()
    with TestClient(app) as other:
        sign_up(other, "carol@example.com")
        other = as_token(other, token_for(other))
        theirs = other.post("/targets", files={"file": ("cat.jpg", TARGET, "image/jpeg")})
        assert theirs.status_code == 201 and theirs.json()["id"] != mine["id"]


def test_history_filters_by_workspace_and_text(app, client: TestClient,
                                               photos_uploaded: str) -> None:
    team, bob = _team_with_viewer(app, client)
    team_library = client.post("/libraries", json={"name": "Family album",
                                                   "team_id": team}).json()["id"]
    files = [("files", (f"t{i}.jpg", jpeg_bytes(20 + i), "image/jpeg")) for i in range(3)]
    client.post(f"/libraries/{team_library}/images", files=files)
    personal = _collage(client, photos_uploaded, name="sunset.jpg")
    teamwork = _collage(client, team_library, jpeg_bytes(5, (120, 160)), name="Portrait.JPG")

    def ids(who: TestClient, **query) -> list[str]:
        return [c["id"] for c in who.get("/collages", params=query).json()["items"]]

    assert set(ids(client)) == {personal["id"], teamwork["id"]}
    assert ids(client, workspace="personal") == [personal["id"]]
    assert ids(client, workspace=team) == [teamwork["id"]]
    assert ids(bob, workspace=team) == [teamwork["id"]] and ids(bob, workspace="personal") == []
    assert ids(client, q="portrait") == [teamwork["id"]]  # the target's name, any case
    assert ids(client, q="holiday") == [personal["id"]]  # the library's name
    assert ids(client, q="nothing like it") == []
    assert ids(client, q="%") == []  # a wildcard is a character
    item = client.get("/collages", params={"q": "sunset"}).json()["items"][0]
    assert (item["target_name"], item["library_name"]) == ("sunset.jpg", "Holidays")
    bob.__exit__(None, None, None)
