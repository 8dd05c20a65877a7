"""Stored files are served as what they are, and every response carries the security
headers (issue 13, finding 1 and the headers of finding 6), on SQLite and PostgreSQL.

The attack: a valid JPEG whose comment holds ``<script>``, uploaded as ``cat.html`` with
``Content-Type: text/html``. It is accepted (it is a JPEG), and must come back as
``image/jpeg``, ``nosniff``, with the stored-file policy (a sandbox without scripts) and a
file name with the real extension. Markup renamed ``.jpg`` is refused at upload.
The derived files of a finished collage are checked against a live service in
tests/integration/test_served_files.py; the browser's side in tests/browser/test_security.py.
"""

from __future__ import annotations

import html.parser
import io

import pytest
from fastapi.testclient import TestClient
from PIL import Image

from backend.api.headers import APP_CSP
from backend.api.routers.files import FILE_CSP
from tests.conftest import synthetic_photo
from tests.integration.api.conftest import jpeg_bytes, png_bytes
from tests.integration.hostile_files import DISGUISED, SCRIPT, script_jpeg
from worker.context import WorkerContext
from worker.indexing import index_library

SECURITY = {
    "x-content-type-options": "nosniff",
    "x-frame-options": "DENY",
    "referrer-policy": "same-origin",
    "cross-origin-opener-policy": "same-origin",
}


def assert_secured(response, csp: str = APP_CSP) -> None:
    """The response carries every security header, ``csp`` as its policy, no banner."""
    for name, value in SECURITY.items():
        assert response.headers.get(name) == value, (response.request.url, name)
    assert response.headers.get("content-security-policy") == csp, response.request.url
    assert "server" not in response.headers


def assert_stored_image(response, media: str, disposition: str) -> None:
    assert response.status_code == 200, response.text
    assert response.headers["content-type"] == media
    assert response.headers["content-disposition"] == disposition
    assert_secured(response, FILE_CSP)


def test_a_script_jpeg_named_html_is_served_as_a_jpeg_target(client: TestClient) -> None:
    data = script_jpeg()
    assert SCRIPT.encode() in data and Image.open(io.BytesIO(data)).format == "JPEG"
    answer = client.post("/targets", files={"file": ("cat.html", data, "text/html")})
    assert answer.status_code == 201, answer.text
    image = client.get(answer.json()["url"])
    assert_stored_image(image, "image/jpeg", 'inline; filename="cat.jpg"')
    assert image.content == data  # the bytes are kept as sent; only how they are served


@pytest.mark.parametrize("kind", sorted(DISGUISED))
def test_markup_renamed_jpg_is_refused_as_a_target_and_as_a_photo(
        client: TestClient, library_id: str, kind: str) -> None:
    name, data = f"{kind}-cat.jpg", DISGUISED[kind]
    target = client.post("/targets", files={"file": (name, data, "image/jpeg")})
    assert target.status_code == 422, target.text
    assert target.json()["error"]["code"] == "not_an_image"
    upload = client.post(f"/libraries/{library_id}/images",
                         files=[("files", (name, data, "image/jpeg"))])
    (answer,) = upload.json()["files"]
    assert answer["status"] == "rejected" and "not an image" in answer["reason"], answer


def test_photos_are_typed_by_their_content_not_their_name(
        client: TestClient, library_id: str, indexer: WorkerContext) -> None:
    png = png_bytes(synthetic_photo(96, 128, seed=5))
    files = [("files", ("cat.html", script_jpeg(), "text/html")),
             ("files", ("holiday.jpg", png, "image/jpeg")),
             ("files", ("plain.jpg", jpeg_bytes(6), "image/jpeg"))]
    upload = client.post(f"/libraries/{library_id}/images", files=files).json()
    assert upload["accepted"] == 3, upload
    index_library(indexer, library_id)
    images = {i["name"]: i for i in client.get(f"/libraries/{library_id}/images").json()["items"]}
    assert_stored_image(client.get(images["cat.html"]["original_url"]), "image/jpeg",
                        'inline; filename="cat.jpg"')
    assert_stored_image(client.get(images["holiday.jpg"]["original_url"]), "image/png",
                        'inline; filename="holiday.png"')
    for image in images.values():
        assert image["state"] == "indexed", image
        thumbnail = client.get(image["thumbnail_url"])
        assert_stored_image(thumbnail, "image/jpeg",
                            f'inline; filename="thumbnail-{image["id"]}.jpg"')


def test_a_file_name_is_sanitised_in_its_content_disposition(client: TestClient) -> None:
    name = 'a"b;c\r\nd\\e/../évil name.html'
    answer = client.post("/targets", files={"file": (name, script_jpeg(seed=2), "text/html")})
    assert answer.status_code == 201, answer.text
    image = client.get(answer.json()["url"])
    # the path part is dropped, then everything but letters, digits and _.- becomes "_"
    assert_stored_image(image, "image/jpeg",
                        "inline; filename*=utf-8''%C3%A9vil_name.jpg")


def test_every_kind_of_response_carries_the_security_headers(client: TestClient) -> None:
    responses = [
        client.get("/health"), client.get("/"), client.get("/js/app.js"),
        client.get("/css/app.css"), client.get("/openapi.json"), client.get("/docs"),
        client.get("/params/schema"), client.get("/no/such/route"),
        client.get("/targets/nope"),  # 404 of a route
        client.post("/libraries", json={"name": ""}),  # 422
        client.get("/libraries", headers={"Authorization": "Bearer pct_wrong"}),  # 401
        client.post("/targets", content=b"x", headers={"Content-Length": str(2**40)}),  # 413
    ]
    assert [r.status_code for r in responses] == [200] * 7 + [404, 404, 422, 401, 413]
    for response in responses:
        assert_secured(response)


def test_an_unhandled_error_carries_them_too(app) -> None:
    def boom() -> None:
        msg = "a bug"
        raise RuntimeError(msg)

    app.add_api_route("/test-boom", boom)  # a route with a bug, on the real app,
    app.router.routes.insert(0, app.router.routes.pop())  # before the front-end's mount
    with TestClient(app, raise_server_exceptions=False) as client:
        response = client.get("/test-boom")
    assert response.status_code == 500
    assert_secured(response)


class _Scripts(html.parser.HTMLParser):
    """The ``<script>`` elements of a page: their ``src`` and inline text."""

    def __init__(self) -> None:
        super().__init__()
        self.scripts: list[dict[str, str]] = []
        self.attributes: list[str] = []
        self._open = False

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        self.attributes += [name for name, _ in attrs]
        if tag == "script":
            self.scripts.append({"src": dict(attrs).get("src") or "", "text": ""})
            self._open = True

    def handle_endtag(self, tag: str) -> None:
        self._open = self._open and tag != "script"

    def handle_data(self, data: str) -> None:
        if self._open:
            self.scripts[-1]["text"] += data


@pytest.mark.parametrize("path", ["/docs", "/redoc", "/"])
def test_pages_have_no_inline_script_and_their_files_are_ours(client: TestClient,
                                                              path: str) -> None:
    page = client.get(path)
    assert page.status_code == 200 and page.headers["content-type"].startswith("text/html")
    parser = _Scripts()
    parser.feed(page.text)
    assert parser.scripts and all(s["src"].startswith("/") and not s["text"].strip()
                                  for s in parser.scripts), parser.scripts
    assert not [a for a in parser.attributes if a.startswith("on") or a == "style"]
    for script in parser.scripts:
        asset = client.get(script["src"])
        assert asset.status_code == 200, script
        assert asset.headers["content-type"].startswith("text/javascript")
        assert_secured(asset)


def test_redoc_policy_adds_only_a_fresh_style_nonce_hashes_and_a_blob_worker(
        client: TestClient) -> None:
    first, second = client.get("/redoc"), client.get("/redoc")
    policies = [r.headers["content-security-policy"] for r in (first, second)]
    nonces = [p.split("'nonce-")[1].split("'")[0] for p in policies]
    assert nonces[0] != nonces[1] and f'data-nonce="{nonces[0]}"' in first.text
    directives = dict(d.strip().split(" ", 1) for d in policies[0].split(";"))
    app = dict(d.strip().split(" ", 1) for d in APP_CSP.split(";"))
    assert directives.pop("worker-src") == "blob:"
    assert directives.pop("style-src").startswith(f"'self' 'nonce-{nonces[0]}' 'sha256-")
    app.pop("style-src")
    assert directives == app  # scripts, objects, frames, forms: as strict as the app's
    bundle = client.get("/docs/assets/redoc.standalone.js")
    assert bundle.status_code == 200 and b"https://cdn.redoc.ly" not in bundle.content


def test_docs_assets_are_a_closed_list(client: TestClient) -> None:
    for name in ("../headers.py", "core.py", "..%2Fheaders.py"):
        assert client.get(f"/docs/assets/{name}").status_code == 404
