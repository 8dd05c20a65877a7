"""Every file route of a live ``photocollage serve`` answers with the type of what the file
is, a safe Content-Disposition and the security headers; no answer names the server.

A collage is made end to end from a hostile target (a JPEG whose comment holds a script,
uploaded as ``cat.html``) and a library holding the same kind of photo; then each stored
or derived file is fetched: the target, an original and its thumbnail, every pass image,
the result, the passes animation, the label map, the plan and a print render.
"""

from __future__ import annotations

import io
import json
import os
import signal
from collections.abc import Iterator
from dataclasses import dataclass

import httpx
import pytest
from PIL import Image

from backend.api.headers import APP_CSP
from backend.api.routers.files import FILE_CSP
from tests.integration.api.conftest import jpeg_bytes
from tests.integration.hostile_files import script_jpeg
from tests.integration.workers import free_port, start_serve, wait_for

FORMATS = {"image/jpeg": "JPEG", "image/png": "PNG", "image/gif": "GIF"}


@dataclass
class Finished:
    http: httpx.Client
    job: dict
    target: dict
    photos: dict[str, dict]


@pytest.fixture(scope="module")
def http(tmp_path_factory: pytest.TempPathFactory) -> Iterator[httpx.Client]:
    """An API token's client of a fresh ``photocollage serve`` (no sample library)."""
    tmp = tmp_path_factory.mktemp("served-files")
    port = free_port()
    log = tmp / "serve.log"
    process = start_serve(tmp / "data", port, log, sample_library="false")
    client = httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=30)

    def up() -> bool:
        if process.poll() is not None:
            raise RuntimeError(f"serve exited: {log.read_text()[-3000:]}")
        try:
            return client.get("/health").status_code == 200
        except httpx.TransportError:
            return False

    try:
        wait_for(up, timeout=90, what="photocollage serve")
        answer = client.post("/auth/signup", json={"email": "admin@example.com",
                                                   "password": "correct horse battery"})
        assert answer.status_code == 201, answer.text
        token = client.post("/tokens", json={"name": "files"},
                            headers={"X-CSRF-Token": answer.json()["csrf_token"]})
        client.cookies.clear()
        client.headers["Authorization"] = f"Bearer {token.json()['token']}"
        yield client
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
        client.close()


@pytest.fixture(scope="module")
def finished(http: httpx.Client) -> Finished:
    library = http.post("/libraries", json={"name": "Hostile"}).json()
    files = [("files", (f"p{i}.jpg", jpeg_bytes(i), "image/jpeg")) for i in range(8)]
    files.append(("files", ("cat.html", script_jpeg(seed=31), "text/html")))
    assert http.post(f"/libraries/{library['id']}/images", files=files).json()["accepted"] == 9

    def indexed() -> bool:
        return http.get(f"/libraries/{library['id']}").json()["states"]["indexed"] == 9

    wait_for(indexed, timeout=120, what="indexing")
    photos = {p["name"]: p for p in
              http.get(f"/libraries/{library['id']}/images").json()["items"]}
    target = http.post("/targets", files={"file": ("cat.html", script_jpeg(seed=7,
                                                                            size=(192, 256)),
                                                   "text/html")}).json()
    started = http.post("/collages", json={"library_id": library["id"],
                                           "target_id": target["id"], "seed": 1,
                                           "params": {"size": 256, "levels": 2}})
    assert started.status_code == 202, started.text

    def done() -> dict | None:
        job = http.get(started.json()["urls"]["self"]).json()
        assert job["state"] not in ("failed", "cancelled"), job
        return job if job["state"] == "succeeded" else None

    job = wait_for(done, timeout=240, interval=0.5, what="the collage")
    return Finished(http, job, target, photos)


def _print(finished: Finished) -> httpx.Response:
    """A print render at the plan's own size (the quickest), asked for by POST."""
    url = finished.job["urls"]["prints"]
    size = min(finished.http.get(url).json()["sizes"])
    asked = finished.http.post(url, json={"size": size})
    assert asked.status_code in (200, 202), asked.text

    def rendered() -> httpx.Response | None:
        response = finished.http.get(f"{url}/{size}.png")
        return response if response.status_code == 200 else None

    return wait_for(rendered, timeout=120, interval=0.5, what="the print render")


def _pyramid(finished: Finished) -> list[tuple[httpx.Response, str, str]]:
    """The deep-zoom pyramid at the plan's own size, asked for by POST: its descriptor and
    its deepest corner tile, with the type and disposition each must have."""
    url = finished.job["urls"]["prints"]
    size = min(finished.http.get(url).json()["sizes"])
    asked = finished.http.post(url, json={"size": size, "format": "dzi"})
    assert asked.status_code in (200, 202), asked.text
    base = f"/collages/{finished.job['id']}"

    def rendered() -> httpx.Response | None:
        response = finished.http.get(f"{base}/zoom.dzi", params={"size": size})
        return response if response.status_code == 200 else None

    dzi = wait_for(rendered, timeout=120, interval=0.5, what="the pyramid")
    level = (size - 1).bit_length()
    tile = finished.http.get(f"{base}/zoom_files/{level}/0_0.jpg", params={"size": size})
    return [(dzi, "application/xml", 'inline; filename="zoom.xml"'),
            (tile, "image/jpeg", f'inline; filename="zoom-{level}-0-0.jpg"')]


def test_every_file_route_serves_what_the_file_is(finished: Finished) -> None:
    job, http = finished.job, finished.http
    cat = finished.photos["cat.html"]
    expected = [  # url, media type, disposition
        (finished.target["url"], "image/jpeg", 'inline; filename="cat.jpg"'),
        (cat["original_url"], "image/jpeg", 'inline; filename="cat.jpg"'),
        (cat["thumbnail_url"], "image/jpeg", f'inline; filename="thumbnail-{cat["id"]}.jpg"'),
        (job["urls"]["result"], "image/png", f'attachment; filename="collage-{job["id"]}.png"'),
        (job["urls"]["animation"], "image/gif",
         f'attachment; filename="collage-{job["id"]}-passes.gif"'),
        (job["urls"]["labels"], "image/png", f'inline; filename="collage-{job["id"]}-labels.png"'),
        (job["urls"]["plan"], "application/json",
         f'attachment; filename="collage-{job["id"]}-plan.json"'),
    ]
    assert len(job["passes"]) >= 2
    for row in job["passes"]:
        for kind, url in row["urls"].items():
            name = f"collage-{job['id']}-pass-{row['level']}-{kind}.png"
            expected.append((url, "image/png", f'inline; filename="{name}"'))
    responses = [(http.get(url), media, disposition) for url, media, disposition in expected]
    responses.append((_print(finished), "image/png",
                      f'attachment; filename="collage-{job["id"]}-256.png"'))
    responses.extend(_pyramid(finished))
    for response, media, disposition in responses:
        where = str(response.request.url)
        assert response.status_code == 200, (where, response.text)
        assert response.headers["content-type"] == media, where
        assert response.headers["content-disposition"] == disposition, where
        assert response.headers["x-content-type-options"] == "nosniff", where
        assert response.headers["content-security-policy"] == FILE_CSP, where
        assert response.headers["x-frame-options"] == "DENY", where
        if media in FORMATS:  # the body is what the type says
            assert Image.open(io.BytesIO(response.content)).format == FORMATS[media], where
        elif media == "application/xml":
            assert b"<Image" in response.content and b'TileSize="254"' in response.content
        else:
            assert json.loads(response.content)["tiles"], where


def test_no_answer_names_the_server(finished: Finished) -> None:
    http = finished.http
    responses = [http.get("/health"), http.get("/"), http.get("/docs"),
                 http.get("/no/such/route"), http.get(finished.target["url"]),
                 http.post("/libraries", json={}),
                 httpx.get(http.base_url.join("/libraries"))]  # signed out: 401
    assert [r.status_code for r in responses] == [200, 200, 200, 404, 200, 422, 401]
    for response in responses:
        assert "server" not in response.headers, (response.request.url, response.headers)
        assert response.headers["x-content-type-options"] == "nosniff"
    assert responses[1].headers["content-security-policy"] == APP_CSP
