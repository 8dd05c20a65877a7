"""``sniff_format``: what a stored file is, from its header, whatever its name said."""

from __future__ import annotations

import io
from pathlib import Path

import pytest
from PIL import Image

from backend.services.images import MEDIA_TYPES, sniff_format
from tests.conftest import synthetic_photo
from tests.integration.hostile_files import DISGUISED, script_jpeg
from tests.unit.worker.engine.test_io import _png_header_only


def _encoded(kind: str) -> bytes:
    buffer = io.BytesIO()
    Image.fromarray(synthetic_photo(24, 32, seed=1)).save(buffer, kind)
    return buffer.getvalue()


@pytest.mark.parametrize("kind", ["JPEG", "PNG", "GIF", "WEBP", "TIFF", "BMP"])
def test_each_accepted_format_is_recognised_under_a_misleading_name(
        tmp_path: Path, kind: str) -> None:
    path = tmp_path / "photo.html"
    path.write_bytes(_encoded(kind))
    assert sniff_format(path) == kind
    assert MEDIA_TYPES[kind][0].startswith("image/")


def test_a_jpeg_carrying_a_script_is_a_jpeg(tmp_path: Path) -> None:
    path = tmp_path / "cat.html"
    path.write_bytes(script_jpeg())
    assert sniff_format(path) == "JPEG"


@pytest.mark.parametrize("data", [*DISGUISED.values(), b"", b"\xff\xd8\xff", b"GIF8",
                                  b"%PDF-1.7\n" + b"x" * 100],
                         ids=["svg", "html", "empty", "jpeg-magic-only", "gif-magic-only", "pdf"])
def test_anything_else_is_none(tmp_path: Path, data: bytes) -> None:
    path = tmp_path / "photo.jpg"
    path.write_bytes(data)
    assert sniff_format(path) is None


def test_an_image_over_pillows_pixel_limit_is_still_known(tmp_path: Path) -> None:
    # a 16000 px print render is over Pillow's decompression-bomb limit
    path = tmp_path / "print.png"
    path.write_bytes(_png_header_only(16000, 16000))
    assert sniff_format(path) == "PNG"
