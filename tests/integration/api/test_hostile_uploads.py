"""Hostile uploads in one mixed batch: every bad file named with its reason, the rest kept.

One multipart request carries good photos, photos in awkward but valid forms
(animated, CMYK, 16-bit, alpha, greyscale, a JPEG named .png), files that must be
refused (a decompression bomb, too many pixels, zero bytes, zero width, text named
.jpg) and one zip with path-traversal entries, a zip bomb and an image bomb among
good members. The answer is checked file by file; then the library is indexed
in-process (the indexer a worker runs) and every accepted file must be indexed.
Single cases of each are unit-tested in test_images / test_archives / test_io; this is
the whole path at once, on SQLite and PostgreSQL.
"""

from __future__ import annotations

import io
import zipfile

import numpy as np
from fastapi.testclient import TestClient
from PIL import Image

from tests.conftest import synthetic_photo
from tests.integration.api.conftest import jpeg_bytes
from tests.unit.worker.engine.test_io import _png_header_only
from worker.context import WorkerContext
from worker.indexing import index_library

RED, BLUE = (230, 20, 20), (20, 20, 230)


def _encoded(image: Image.Image, fmt: str, **options) -> bytes:
    buffer = io.BytesIO()
    image.save(buffer, format=fmt, **options)
    return buffer.getvalue()


def _photo(seed: int) -> Image.Image:
    return Image.fromarray(synthetic_photo(96, 128, seed=seed))


def _animated_gif() -> bytes:
    red, blue = (Image.new("RGB", (64, 48), colour) for colour in (RED, BLUE))
    return _encoded(red, "GIF", save_all=True, append_images=[blue], duration=100, loop=0)


def _rgba_png() -> bytes:
    image = _photo(31).convert("RGBA")
    image.putalpha(Image.linear_gradient("L").resize((128, 96)))
    return _encoded(image, "PNG")


def _grey16_png() -> bytes:
    levels = np.arange(96 * 128, dtype=np.uint16).reshape(96, 128) * 5  # up to 61435
    return _encoded(Image.fromarray(levels), "PNG")


def _zip(members: dict[str, bytes]) -> bytes:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as archive:
        for name, data in members.items():
            archive.writestr(name, data)
    return buffer.getvalue()


#: name, content, what the upload answers, and a piece of the reason for a refusal.
FILES = [
    ("good-1.jpg", jpeg_bytes(1), "accepted", None),
    ("good-2.jpg", jpeg_bytes(2), "accepted", None),
    ("animated.gif", _animated_gif(), "accepted", None),
    ("cmyk.jpg", _encoded(_photo(32).convert("CMYK"), "JPEG", quality=90), "accepted", None),
    ("grey16.png", _grey16_png(), "accepted", None),
    ("alpha.png", _rgba_png(), "accepted", None),
    ("grey.png", _encoded(_photo(33).convert("L"), "PNG"), "accepted", None),
    ("jpeg-named.png", jpeg_bytes(34), "accepted", None),
    ("bomb.png", _png_header_only(30000, 30000), "rejected",
     "too many pixels (limit 4,000,000): possibly a decompression bomb"),
    ("huge.png", _png_header_only(5000, 4000), "rejected",
     "5000x4000 is 20,000,000 pixels, over the limit of 4,000,000"),
    ("zero-bytes.jpg", b"", "rejected", "empty file"),
    ("zero-width.png", _png_header_only(0, 400), "rejected", "corrupt PNG header"),
    ("text-named.jpg", b"Dear diary, today I uploaded a text file.\n" * 20, "rejected",
     "not an image"),
]
#: The members of evil.zip, likewise.
MEMBERS = [
    ("trip/inside.jpg", jpeg_bytes(40), "accepted", None),
    ("../escape.jpg", jpeg_bytes(41), "rejected", "unsafe path"),
    ("/etc/absolute.jpg", jpeg_bytes(42), "rejected", "unsafe path"),
    ("trip/../../up.jpg", jpeg_bytes(43), "rejected", "unsafe path"),
    ("C:\\Windows\\drive.jpg", jpeg_bytes(44), "rejected", "unsafe path"),
    ("zeros.jpg", bytes(5 * 2**20), "rejected", "possible zip bomb"),
    ("trip/bomb.png", _png_header_only(30000, 30000), "rejected", "decompression bomb"),
    ("trip/last.png", _encoded(_photo(45), "PNG"), "accepted", None),
]


def test_one_hostile_batch_names_every_bad_file_and_keeps_the_good_ones(
    client: TestClient, library_id: str, indexer: WorkerContext
) -> None:
    archive = _zip({name: data for name, data, _, _ in MEMBERS})
    files = [("files", (name, data, "application/octet-stream")) for name, data, _, _ in FILES]
    files.append(("files", ("evil.zip", archive, "application/zip")))
    response = client.post(f"/libraries/{library_id}/images", files=files)
    assert response.status_code == 200, response.text
    answers = {f["name"]: f for f in response.json()["files"]}

    expected = FILES + [(f"evil.zip/{name.replace(chr(92), '/')}", data, status, reason)
                        for name, data, status, reason in MEMBERS]
    assert list(answers) == [name for name, *_ in expected]  # in upload order, none left out
    for name, _, status, reason in expected:
        assert answers[name]["status"] == status, (name, answers[name])
        if reason is None:
            assert answers[name]["reason"] is None and answers[name]["image_id"], name
        else:
            assert reason in answers[name]["reason"], (name, answers[name]["reason"])

    # the indexer decodes what the header check let through: all of it is usable
    accepted = {name for name, _, status, _ in expected if status == "accepted"}
    totals = index_library(indexer, library_id)
    assert (totals["indexed"], totals["rejected"]) == (len(accepted), 0)
    images = client.get(f"/libraries/{library_id}/images").json()["items"]
    assert {i["name"] for i in images} == accepted
    for image in images:
        assert image["state"] == "indexed", image
        assert image["thumbnail_url"] and image["width"] and image["height"], image
    by_name = {i["name"]: i for i in images}
    assert (by_name["jpeg-named.png"]["width"], by_name["jpeg-named.png"]["height"]) == (128, 96)
    # the animated GIF is indexed from its first frame (red), not its last (blue)
    thumbnail = client.get(by_name["animated.gif"]["thumbnail_url"])
    mean = np.asarray(Image.open(io.BytesIO(thumbnail.content)).convert("RGB")).mean(axis=(0, 1))
    np.testing.assert_allclose(mean, RED, atol=12)
