"""Print files written by libvips from a raw render: the DPI asked for, the pixels kept,
and the Deep Zoom pyramid's layout."""

from __future__ import annotations

import io
import math
import zipfile
from pathlib import Path

import cv2
import numpy as np
import pytest
from PIL import Image

from tests.conftest import synthetic_photo
from worker.print_files import TILE_SIZE, Output, save, write_raw

SHAPE = (300, 700)


@pytest.fixture
def raw(tmp_path: Path) -> tuple[Path, np.ndarray]:
    # without its pixel noise (which JPEG cannot keep): what is left of an error is a shift
    pixels = cv2.GaussianBlur(synthetic_photo(*SHAPE, seed=3), (0, 0), 1.5)
    rows: list[int] = []
    strips = [(top, pixels[top:top + 128]) for top in range(0, SHAPE[0], 128)]
    write_raw(tmp_path / "print.raw", strips, SHAPE[0], lambda done, total: rows.append(done))
    assert rows == [128, 256, 300]
    return tmp_path / "print.raw", pixels


@pytest.mark.parametrize(("kind", "dpi", "lossless"), [
    ("jpeg", 300, False), ("jpeg", 150, False), ("tiff", 300, True), ("tiff", 150, True),
    ("png", 300, True)])
def test_a_print_file_carries_the_dpi_asked_for(raw, tmp_path, kind, dpi, lossless):
    path, pixels = raw
    out = save(path, SHAPE, Output(kind, dpi, 85), tmp_path)
    with Image.open(out) as image:
        assert image.format == kind.upper()
        assert tuple(round(v) for v in image.info["dpi"]) == (dpi, dpi)
        read = np.asarray(image.convert("RGB")).astype(int)
    error = np.abs(read - pixels).mean()
    assert error == 0 if lossless else error < 2


def test_the_pyramid_is_the_deep_zoom_layout_of_the_render(raw, tmp_path):
    path, pixels = raw
    out = save(path, SHAPE, Output("dzi"), tmp_path)
    deepest = math.ceil(math.log2(max(SHAPE)))
    with zipfile.ZipFile(out) as pyramid:
        assert all(info.compress_type == zipfile.ZIP_STORED for info in pyramid.infolist())
        dzi = pyramid.read("zoom.dzi").decode()
        levels = {int(n.split("/")[1]) for n in pyramid.namelist() if n.endswith(".jpg")}
        tile = pyramid.read(f"zoom_files/{deepest}/1_1.jpg")
        top = pyramid.read("zoom_files/0/0_0.jpg")
    assert f'TileSize="{TILE_SIZE}"' in dzi and 'Overlap="1"' in dzi
    assert 'Width="700"' in dzi and 'Height="300"' in dzi
    assert levels == set(range(deepest + 1))
    assert Image.open(io.BytesIO(top)).size == (1, 1)
    read = np.asarray(Image.open(io.BytesIO(tile)).convert("RGB")).astype(int)
    start = TILE_SIZE - 1  # the tile's one-pixel overlap with its neighbours
    crop = pixels[start:start + read.shape[0], start:start + read.shape[1]]
    assert read.shape == (SHAPE[0] - start, TILE_SIZE + 2, 3)
    assert np.abs(read - crop).mean() < 2
    shifted = pixels[start:start + read.shape[0], start + 1:start + read.shape[1]]
    assert np.abs(read[:, :-1] - shifted).mean() > 2 * np.abs(read - crop).mean()


def test_a_raw_render_of_the_wrong_size_is_refused(raw, tmp_path):
    path, _pixels = raw
    with pytest.raises(ValueError, match="bytes"):
        save(path, (SHAPE[0] + 1, SHAPE[1]), Output("png"), tmp_path)


def test_an_unknown_format_is_refused():
    with pytest.raises(ValueError, match="format"):
        Output("gif")
