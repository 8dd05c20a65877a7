"""Serving stored objects: the type from the content, a safe Content-Disposition."""

from __future__ import annotations

import io
from pathlib import Path

import pytest
from PIL import Image

from backend.api.routers.files import (
    FILE_CSP,
    content_disposition,
    safe_filename,
    stored_image,
    stored_json,
)
from backend.storage import LocalStorage
from tests.conftest import synthetic_photo


@pytest.mark.parametrize(("name", "extension", "expected"), [
    ("cat.html", ".jpg", "cat.jpg"),
    ("holiday.JPG", ".png", "holiday.png"),
    ("archive.tar.gz", ".jpg", "archive.tar.jpg"),
    ("../../etc/passwd", ".jpg", "passwd.jpg"),
    ("C:\\Users\\me\\photo.bmp", ".bmp", "photo.bmp"),
    ('a"b;c\r\nd.svg', ".jpg", "a_b_c_d.jpg"),
    (".htaccess", ".jpg", "htaccess.jpg"),
    ("...", ".jpg", "file.jpg"),
    ("", ".png", "file.png"),
    (None, ".png", "file.png"),
    ("été à la mer.jpeg", ".jpg", "été_à_la_mer.jpg"),
    ("x" * 300 + ".jpg", ".jpg", "x" * 100 + ".jpg"),
])
def test_safe_filename(name: str | None, extension: str, expected: str) -> None:
    assert safe_filename(name, extension) == expected


def test_content_disposition_quotes_ascii_and_encodes_the_rest() -> None:
    assert content_disposition("inline", "cat.jpg") == 'inline; filename="cat.jpg"'
    assert (content_disposition("attachment", "été.jpg")
            == "attachment; filename*=utf-8''%C3%A9t%C3%A9.jpg")


@pytest.fixture
def storage(tmp_path: Path) -> LocalStorage:
    return LocalStorage(tmp_path / "objects")


def _put(storage: LocalStorage, data: bytes) -> str:
    return storage.put_stream(io.BytesIO(data), suffix="")


def test_an_image_is_served_as_its_format_inline_or_as_a_download(
        storage: LocalStorage) -> None:
    buffer = io.BytesIO()
    Image.fromarray(synthetic_photo(24, 32)).save(buffer, "GIF")
    key = _put(storage, buffer.getvalue())
    shown = stored_image(storage, key, "anim.png")
    assert shown.media_type == "image/gif"
    assert shown.headers["content-disposition"] == 'inline; filename="anim.gif"'
    assert shown.headers["content-security-policy"] == FILE_CSP
    saved = stored_image(storage, key, "anim.png", download=True)
    assert saved.headers["content-disposition"] == 'attachment; filename="anim.gif"'


def test_a_stored_object_that_is_no_image_is_an_opaque_attachment(
        storage: LocalStorage) -> None:
    key = _put(storage, b"<html><script>alert(1)</script></html>")
    response = stored_image(storage, key, "page.html")
    assert response.media_type == "application/octet-stream"
    assert response.headers["content-disposition"] == 'attachment; filename="page.bin"'
    assert response.headers["content-security-policy"] == FILE_CSP


def test_a_plan_is_a_json_attachment(storage: LocalStorage) -> None:
    response = stored_json(storage, _put(storage, b"{}"), "collage-1-plan")
    assert response.media_type == "application/json"
    assert response.headers["content-disposition"] == 'attachment; filename="collage-1-plan.json"'


def test_a_missing_object_raises(storage: LocalStorage) -> None:
    with pytest.raises(FileNotFoundError):
        stored_image(storage, "ab/" + "0" * 62, "x")
