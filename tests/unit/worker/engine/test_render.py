"""Tests of worker.engine.render: print-size rendering in strips, streamed to PNG."""

from __future__ import annotations

import io

import cv2
import numpy as np
import pytest
from PIL import Image

from tests.conftest import synthetic_photo
from worker.engine.render import _print_photo, print_shape, render_png, render_strips


def test_an_enlarged_photo_resampled_in_its_window_is_the_window_of_the_whole() -> None:
    source = synthetic_photo(60, 80, seed=3).astype(np.float32) / 255
    whole = cv2.resize(cv2.convertScaleAbs(source, alpha=255.0), (400, 300),
                       interpolation=cv2.INTER_CUBIC)  # brute force: all of it, then crop
    window = (37, 151, 210, 333)
    part = _print_photo(source, (300, 400), window)
    assert part.shape == (210 - 37, 333 - 151, 3) and part.dtype == np.uint8
    reference = whole[37:210, 151:333].astype(int)
    assert np.abs(part.astype(int) - reference).max() <= 2  # rounding only


def test_a_shrunk_photo_is_the_window_of_the_area_resampled_whole() -> None:
    source = synthetic_photo(300, 400, seed=4).astype(np.float32) / 255
    part = _print_photo(source, (60, 80), (10, 20, 50, 70))
    whole = cv2.resize(cv2.convertScaleAbs(source, alpha=255.0), (80, 60),
                       interpolation=cv2.INTER_AREA)
    np.testing.assert_array_equal(part, whole[10:50, 20:70])


def _plan_of_two_tiles() -> tuple[dict, np.ndarray, np.ndarray, np.ndarray, dict]:
    """A 20 x 30 plan: the left and right halves, each photo reaching off the canvas."""
    labels = np.zeros((20, 30), np.int32)
    labels[:, 15:] = 1
    tiles = [{"translation": [-4, -6], "size": [28, 24], "photo": {"sha256": "a"}},
             {"translation": [0, 12], "size": [20, 30], "photo": {"sha256": "b"}}]
    photos = {"a": synthetic_photo(28, 24, seed=1), "b": synthetic_photo(20, 30, seed=2)}
    plan = {"size": [20, 30], "tiles": tiles, "params": {"feather": 2.0}}
    correction = np.zeros((20, 30, 3), np.float32)
    strength = np.zeros((20, 30), np.float32)
    return plan, labels, correction, strength, photos


def test_the_png_is_the_strips_and_a_tile_away_from_seams_is_its_photo() -> None:
    plan, labels, correction, strength, photos = _plan_of_two_tiles()

    def load(tile, shape):
        return photos[tile["photo"]["sha256"]].astype(np.float32) / 255

    size = 300
    strips = list(render_strips(plan, labels, correction, strength, load, size=size,
                                strip_rows=64))
    assert [top for top, _ in strips] == [0, 64, 128, 192]
    image = np.concatenate([s for _, s in strips])
    assert image.shape == (*print_shape(plan, size), 3) == (200, 300, 3)
    out = io.BytesIO()
    seen: list[tuple[int, int]] = []
    assert render_png(out, plan, labels, correction, strength, load, size=size,
                      strip_rows=64, on_rows=lambda done, total: seen.append((done, total))
                      ) == (200, 300)
    np.testing.assert_array_equal(np.asarray(Image.open(out)), image)
    assert seen == [(64, 200), (128, 200), (192, 200), (200, 200)]
    # tile 1 (right half, its photo exactly on the canvas from column 120) far from the seam
    photo = cv2.resize(photos["b"], (300, 200), interpolation=cv2.INTER_CUBIC)
    inner = image[:, 200:].astype(int) - photo[:, 80:180].astype(int)
    assert np.abs(inner).mean() < 2.0


def test_a_failing_progress_callback_stops_the_render() -> None:
    plan, labels, correction, strength, photos = _plan_of_two_tiles()

    def stop(done: int, total: int) -> None:
        raise RuntimeError("lost")

    with pytest.raises(RuntimeError, match="lost"):
        render_png(io.BytesIO(), plan, labels, correction, strength,
                   lambda tile, shape: photos[tile["photo"]["sha256"]] / 255.0, size=90,
                   on_rows=stop)
