"""Tests of worker.engine.recognition: SIFT features and finding a tile's photo again."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import skimage.data

from worker.engine.descriptors import PREVIEW_SIDE, resize_long_side
from worker.engine.recognition import (
    MAX_KEYPOINTS,
    MIN_INLIERS,
    FeatureIndex,
    decode_features,
    encode_features,
    features_of_jpeg,
    photo_features,
    recognise_tiles,
)

#: Textured real photos (scikit-image's), the library of these tests.
NAMES = ("astronaut", "coffee", "chelsea", "rocket", "hubble_deep_field")


@pytest.fixture(scope="module")
def photos() -> list[np.ndarray]:
    return [resize_long_side(np.ascontiguousarray(getattr(skimage.data, n)()), PREVIEW_SIDE,
                             enlarge=False) for n in NAMES]


@pytest.fixture(scope="module")
def index(photos: list[np.ndarray]) -> FeatureIndex:
    flat = np.full((300, 400, 3), 128, np.uint8)  # a photo with no keypoint takes no part
    return FeatureIndex([photo_features(p) for p in [*photos, flat]])


def _two_tiles(left: np.ndarray, right: np.ndarray, *, factor: int = 3,
               shape: tuple[int, int] = (120, 240)) -> tuple[np.ndarray, np.ndarray, float]:
    """A rendering of two tiles side by side (``factor`` x the working ``shape``): each
    shows its whole photo shrunk to the tile; the working label map; the shown side."""
    height, width = shape
    half = width // 2
    labels = np.zeros(shape, np.int32)
    labels[:, half:] = 1
    side = factor * half
    tiles = [cv2.resize(image, (side, factor * height), interpolation=cv2.INTER_AREA)
             for image in (left, right)]
    return np.concatenate(tiles, axis=1), labels, float(side)


def test_photo_features_keep_the_strongest_in_long_side_units(photos) -> None:
    features = photo_features(photos[0])
    assert 0 < len(features) <= MAX_KEYPOINTS
    assert features.side == max(photos[0].shape[:2])
    assert features.descriptors.dtype == np.uint8 and features.descriptors.shape[1] == 128
    rows, cols = features.points[:, 0], features.points[:, 1]
    assert rows.max() <= photos[0].shape[0] / features.side and cols.max() <= 1.0
    few = photo_features(photos[0], limit=50)
    assert len(few) == 50
    with pytest.raises(ValueError, match="limit must be >= 1"):
        photo_features(photos[0], limit=0)
    with pytest.raises(ValueError, match=r"\(M, N, 3\)"):
        photo_features(photos[0][..., 0])


def test_features_round_trip_through_their_file() -> None:
    ok, jpeg = cv2.imencode(".jpg", skimage.data.coffee()[..., ::-1])
    assert ok
    features = features_of_jpeg(jpeg.tobytes())
    again = decode_features(encode_features(features))
    np.testing.assert_array_equal(again.points, features.points)
    np.testing.assert_array_equal(again.descriptors, features.descriptors)
    assert again.side == features.side == 600
    with pytest.raises(ValueError, match="not a SIFT feature file"):
        decode_features(b"not a file")
    with pytest.raises(ValueError, match="cannot be decoded"):
        features_of_jpeg(b"junk")


def test_a_tile_cut_from_a_textured_photo_is_found(photos, index) -> None:
    image, labels, side = _two_tiles(photos[0], photos[1])
    found = recognise_tiles(image, labels, np.array([0, 1]), index,
                            shown_sides=np.array([side, side]))
    assert found.recognised.tolist() == [True, True]
    assert (found.votes > found.best_other).all()
    assert (found.inliers >= MIN_INLIERS).all()
    assert found.keypoints.sum() > 0


def test_a_part_of_a_photo_is_found_at_another_scale(photos, index) -> None:
    # the tile shows the centre of the astronaut enlarged (a crop as matching makes)
    h, w = photos[0].shape[:2]
    crop = photos[0][h // 4:3 * h // 4, w // 4:3 * w // 4]
    image, labels, side = _two_tiles(crop, photos[1])
    found = recognise_tiles(image, labels, np.array([0, 1]), index,
                            shown_sides=np.array([2 * side, side]))
    assert found.recognised[0]


def test_a_flat_or_blurred_tile_is_not_found(photos, index) -> None:
    blurred = cv2.GaussianBlur(photos[1], (0, 0), 25)
    image, labels, side = _two_tiles(photos[0], blurred)
    found = recognise_tiles(image, labels, np.array([0, 1]), index,
                            shown_sides=np.array([side, side]))
    assert found.recognised.tolist() == [True, False]
    assert found.votes[1] < MIN_INLIERS
    flat = np.full_like(photos[1], 90)
    image, labels, side = _two_tiles(flat, photos[0])
    found = recognise_tiles(image, labels, np.array([5, 0]), index,
                            shown_sides=np.array([side, side]))
    assert found.recognised.tolist() == [False, True]
    assert found.keypoints[0] == 0


def test_a_tile_showing_another_photo_than_its_plan_is_not_discernible(photos, index) -> None:
    # the plan says tile 1 is the astronaut (0); it shows the coffee (1)
    image, labels, side = _two_tiles(photos[2], photos[1])
    found = recognise_tiles(image, labels, np.array([2, 0]), index,
                            shown_sides=np.array([side, side]))
    assert found.recognised.tolist() == [True, False]
    assert found.other_photo[1] == 1 and found.best_other[1] >= MIN_INLIERS
    assert found.inliers[1] == 0


def test_recognise_tiles_checks_its_inputs(photos, index) -> None:
    image, labels, side = _two_tiles(photos[0], photos[1])
    with pytest.raises(ValueError, match="labels must be"):
        recognise_tiles(image, labels, np.array([0]), index, shown_sides=np.array([side]))
    with pytest.raises(ValueError, match="photo_ids must index"):
        recognise_tiles(image, labels, np.array([0, 9]), index,
                        shown_sides=np.array([side, side]))
    with pytest.raises(ValueError, match="shown_sides"):
        recognise_tiles(image, labels, np.array([0, 1]), index, shown_sides=np.array([side]))
