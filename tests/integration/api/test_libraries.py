"""Libraries and uploads through the REST API (SQLite and PostgreSQL)."""

from __future__ import annotations

import numpy as np
from fastapi.testclient import TestClient

from backend.settings import Settings
from tests.integration.api.conftest import jpeg_bytes, png_bytes, queued_tasks, zip_bytes


def error_of(response) -> dict:
    body = response.json()
    assert set(body) == {"error"} and {"code", "message", "details"} <= set(body["error"])
    return body["error"]


def test_library_crud(client: TestClient) -> None:
    created = client.post("/libraries", json={"name": "  Summer   2026 "})
    assert created.status_code == 201
    library = created.json()
    assert library["name"] == "Summer 2026" and library["photo_count"] == 0
    assert library["states"] == {"pending": 0, "indexed": 0, "rejected": 0}
    client.post("/libraries", json={"name": "Winter"})
    listed = client.get("/libraries").json()
    assert listed["total"] == 2 and {i["name"] for i in listed["items"]} == {
        "Summer 2026",
        "Winter",
    }
    renamed = client.patch(f"/libraries/{library['id']}", json={"name": "Sommer"})
    assert renamed.status_code == 200 and renamed.json()["name"] == "Sommer"
    assert client.get(f"/libraries/{library['id']}").json()["name"] == "Sommer"
    assert client.delete(f"/libraries/{library['id']}").status_code == 204
    missing = client.get(f"/libraries/{library['id']}")
    assert missing.status_code == 404
    assert error_of(missing)["code"] == "library_not_found"


def test_invalid_library_names_are_422_with_the_field(client: TestClient) -> None:
    response = client.post("/libraries", json={"name": ""})
    assert response.status_code == 422
    assert error_of(response)["details"]["field"] == "name"
    blank = client.post("/libraries", json={"name": "   "})
    assert blank.status_code == 422 and error_of(blank)["code"] == "invalid_name"
    assert client.patch("/libraries/nope", json={"name": "x"}).status_code == 404


def test_upload_answers_per_file_and_keeps_the_good_ones(
    client: TestClient, settings: Settings, library_id: str
) -> None:
    good = [jpeg_bytes(i) for i in range(3)]
    archive = zip_bytes(
        {
            "trip/a.jpg": jpeg_bytes(10),
            "trip/b.jpg": jpeg_bytes(11),
            "../evil.jpg": jpeg_bytes(12),
            "notes.txt": b"hello",
            "inner.zip": zip_bytes({"x.jpg": jpeg_bytes(13)}),
        }
    )
    files = [
        ("files", ("one.jpg", good[0], "image/jpeg")),
        ("files", ("two.jpg", good[1], "image/jpeg")),
        ("files", ("again.jpg", good[0], "image/jpeg")),  # same bytes as one.jpg
        ("files", ("broken.jpg", b"\xff\xd8\xff\xe0 not really a jpeg", "image/jpeg")),
        ("files", ("empty.png", b"", "image/png")),
        ("files", ("photos.zip", archive, "application/zip")),
        ("files", ("three.jpg", good[2], "image/jpeg")),
    ]
    response = client.post(f"/libraries/{library_id}/images", files=files)
    assert response.status_code == 200
    body = response.json()
    status = {f["name"]: f["status"] for f in body["files"]}
    assert status == {
        "one.jpg": "accepted",
        "two.jpg": "accepted",
        "again.jpg": "duplicate",
        "broken.jpg": "rejected",
        "empty.png": "rejected",
        "photos.zip/trip/a.jpg": "accepted",
        "photos.zip/trip/b.jpg": "accepted",
        "photos.zip/../evil.jpg": "rejected",
        "photos.zip/notes.txt": "rejected",
        "photos.zip/inner.zip": "rejected",
        "three.jpg": "accepted",
    }
    reasons = {f["name"]: f["reason"] for f in body["files"]}
    assert "unsafe path" in reasons["photos.zip/../evil.jpg"]
    assert "nested archive" in reasons["photos.zip/inner.zip"]
    assert "not an image" in reasons["photos.zip/notes.txt"]
    assert "empty" in reasons["empty.png"]
    assert (body["accepted"], body["duplicates"], body["rejected"]) == (5, 1, 5)
    # the duplicate points at the photo it duplicates
    ids = {f["name"]: f["image_id"] for f in body["files"]}
    assert ids["again.jpg"] == ids["one.jpg"]
    library = client.get(f"/libraries/{library_id}").json()
    assert library["photo_count"] == 5 and library["states"]["pending"] == 5
    assert queued_tasks(settings, "index") == 1
    # a re-upload of the same photos adds nothing
    again = client.post(
        f"/libraries/{library_id}/images", files=[("files", ("copy.jpg", good[1], "image/jpeg"))]
    ).json()
    assert again["files"][0]["status"] == "duplicate" and again["accepted"] == 0
    assert queued_tasks(settings, "index") == 1
    # rejected bytes are not kept in storage: only the 5 accepted originals are
    stored = [p for p in (settings.storage_dir).rglob("*") if p.is_file() and ".tmp" not in p.parts]
    assert len(stored) == 5


def test_images_are_paged_with_state_and_urls(client: TestClient, photos_uploaded: str) -> None:
    page = client.get(f"/libraries/{photos_uploaded}/images", params={"limit": 3}).json()
    assert page["total"] == 4 and len(page["items"]) == 3
    rest = client.get(
        f"/libraries/{photos_uploaded}/images", params={"limit": 3, "offset": 3}
    ).json()
    assert len(rest["items"]) == 1
    assert {i["id"] for i in page["items"]}.isdisjoint({i["id"] for i in rest["items"]})
    image = page["items"][0]
    assert image["state"] == "pending" and image["thumbnail_url"] is None
    original = client.get(image["original_url"])
    assert original.status_code == 200 and original.content[:2] == b"\xff\xd8"
    # not indexed yet: no thumbnail
    assert (
        client.get(f"/libraries/{photos_uploaded}/images/{image['id']}/thumbnail.jpg").status_code
        == 404
    )
    assert (
        client.get(f"/libraries/{photos_uploaded}/images", params={"state": "indexed"}).json()[
            "total"
        ]
        == 0
    )
    assert (
        client.get(f"/libraries/{photos_uploaded}/images", params={"limit": 0}).status_code == 422
    )


def test_delete_image_removes_it_and_requeues_indexing(
    client: TestClient, settings: Settings, photos_uploaded: str
) -> None:
    items = client.get(f"/libraries/{photos_uploaded}/images").json()["items"]
    before = queued_tasks(settings, "index")
    gone = items[0]["id"]
    assert client.delete(f"/libraries/{photos_uploaded}/images/{gone}").status_code == 204
    assert client.get(f"/libraries/{photos_uploaded}/images/{gone}").status_code == 404
    assert client.get(f"/libraries/{photos_uploaded}").json()["photo_count"] == 3
    assert queued_tasks(settings, "index") == before + 1
    assert client.get(items[0]["original_url"]).status_code == 404


def test_an_image_of_another_library_is_not_found(client: TestClient, photos_uploaded: str) -> None:
    other = client.post("/libraries", json={"name": "Other"}).json()["id"]
    image = client.get(f"/libraries/{photos_uploaded}/images").json()["items"][0]["id"]
    response = client.get(f"/libraries/{other}/images/{image}")
    assert response.status_code == 404 and error_of(response)["code"] == "image_not_found"


def test_limits_reject_with_the_limit_named(
    client: TestClient, settings: Settings, library_id: str
) -> None:
    big = png_bytes(np.zeros((2100, 2000, 3), np.uint8))  # 4.2 MP > max_pixels 4 MP
    response = client.post(
        f"/libraries/{library_id}/images", files=[("files", ("big.png", big, "image/png"))]
    ).json()
    assert response["files"][0]["status"] == "rejected"
    assert "4,000,000" in response["files"][0]["reason"]


def test_upload_to_an_unknown_library_is_404(client: TestClient) -> None:
    response = client.post(
        "/libraries/missing/images", files=[("files", ("a.jpg", jpeg_bytes(1), "image/jpeg"))]
    )
    assert response.status_code == 404


def test_an_unreachable_database_is_503_with_retry_after(tmp_path) -> None:
    from backend.main import create_app

    settings = Settings(
        data_dir=tmp_path,
        database_url="postgresql+psycopg://nobody@127.0.0.1:1/x",
        broker_url=f"sqla+sqlite:///{tmp_path / 'broker.db'}",
    )
    with TestClient(create_app(settings)) as client:
        assert client.get("/health").status_code == 503
        response = client.get("/libraries", headers={"Authorization": "Bearer pct_x"})
    assert response.status_code == 503 and response.headers["retry-after"] == "5"
    assert error_of(response)["code"] == "database_unavailable"
