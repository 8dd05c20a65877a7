"""The library's own keypoints predict whether a placement will be recognised (issue 14)."""

from __future__ import annotations

import numpy as np
import pytest
import skimage.data

from tests.conftest import save_image
from worker.engine.index import update_index
from worker.engine.matching import Candidate, TileJob, _recognisable, match_tile
from worker.engine.params import make_params
from worker.engine.pipeline import target_features
from worker.engine.recognisable import SHOWN_KEYPOINTS, recognition_factor, shown_keypoints
from worker.engine.store import Library

WEIGHT = 6.0


def _grid_points(n: int) -> np.ndarray:
    """``n * n`` keypoints on a regular grid over a square photo (units of its side)."""
    rows, cols = np.meshgrid((np.arange(n) + 0.5) / n, (np.arange(n) + 0.5) / n, indexing="ij")
    return np.stack([rows.ravel(), cols.ravel(), np.full(n * n, 0.01), np.zeros(n * n)],
                    axis=1).astype(np.float32)


def test_shown_keypoints_counts_the_photo_keypoints_inside_the_tile_mask() -> None:
    points = _grid_points(10)  # one keypoint per 10% of a 100 px photo, at 5, 15, ..., 95
    mask = np.zeros((40, 40), np.float32)
    mask[:, :20] = 1.0  # only the left half of the box is the tile
    # the photo's top-left at (10, 10) and the tile's box at (30, 30)-(70, 70):
    # the box shows photo pixels 20..59 per side, the mask columns 20..39
    shown = shown_keypoints(points, (100, 100), (10, 10), (30, 30, 70, 70), mask)
    assert shown == 4 * 2  # rows 25, 35, 45, 55; columns 25, 35
    # moved so that the box shows the photo's empty outside: nothing
    assert shown_keypoints(points, (100, 100), (200, 200), (30, 30, 70, 70), mask) == 0
    # a photo shown at twice the size spreads the same keypoints over more pixels
    assert shown_keypoints(points, (200, 200), (10, 10), (30, 30, 70, 70), mask) < shown
    assert shown_keypoints(np.zeros((0, 4), np.float32), (100, 100), (0, 0),
                           (0, 0, 40, 40), mask) == 0


def test_the_factor_falls_from_its_full_weight_to_one_as_keypoints_show() -> None:
    values = [recognition_factor(n, WEIGHT) for n in range(0, 2 * SHOWN_KEYPOINTS, 5)]
    assert values[0] == pytest.approx(1.0 + WEIGHT)
    assert all(a >= b for a, b in zip(values, values[1:], strict=False))
    assert recognition_factor(SHOWN_KEYPOINTS, WEIGHT) == 1.0
    assert recognition_factor(10 * SHOWN_KEYPOINTS, WEIGHT) == 1.0
    assert recognition_factor(0, 0.0) == 1.0


def test_a_placement_showing_no_keypoints_loses_to_one_showing_many_that_matches_about_as_well(
) -> None:
    bbox, mask = (0, 0, 64, 64), np.ones((64, 64), np.float32)
    job = TileJob(0, 0, bbox, mask)
    flat = Candidate(0, (128, 128), (0, 0), 0.030)  # matches better, shows no keypoint
    busy = Candidate(1, (128, 128), (0, 0), 0.040)
    kept_flat = _recognisable(flat, job, np.zeros((0, 4), np.float32), WEIGHT)
    kept_busy = _recognisable(busy, job, _grid_points(20), WEIGHT)  # 100 in the box
    assert kept_busy.energy == pytest.approx(busy.energy)
    assert kept_flat.energy == pytest.approx(flat.energy * (1.0 + WEIGHT))
    assert kept_busy.energy < kept_flat.energy
    # a far better match still wins: a flat sky keeps a flat photo when nothing comes close
    sky = Candidate(0, (128, 128), (0, 0), 0.040 / (2.0 + WEIGHT))
    assert _recognisable(sky, job, np.zeros((0, 4), np.float32), WEIGHT).energy < kept_busy.energy
    # a photo without stored features is left as it is
    assert _recognisable(flat, job, None, WEIGHT) == flat


def test_match_tile_weighs_each_candidate_by_the_keypoints_its_tile_shows(tmp_path) -> None:
    folder = tmp_path / "photos"
    flat = np.full((240, 320, 3), 128, np.uint8)  # no SIFT keypoint anywhere
    sources = {"flat.png": save_image(folder / "flat.png", flat),
               "coffee.png": save_image(folder / "coffee.png", skimage.data.coffee())}
    for _ in update_index(sources, tmp_path / "store", workers=1):
        pass
    library = Library.open(tmp_path / "store")
    target = np.full((256, 256, 3), 0.5, np.float32)
    job = TileJob(0, 0, (64, 64, 192, 192), np.ones((128, 128), np.float32))

    def energies(weight: float) -> dict[str, float]:
        params = make_params({"size": 256, "levels": 1, "w_content": 6.0,
                              "w_recognisable": weight, "reduction_coarse": 1.0,
                              "reduction_fine": 1.0, "centre_bias": 0.0})
        features = target_features(target, [4], params)
        found = match_tile(job, features.match, library, params, keep=8)
        return {library.names[c.photo]: c.energy for c in found}

    weighed, plain = energies(WEIGHT), energies(0.0)
    assert weighed["flat.png"] == pytest.approx(plain["flat.png"] * (1.0 + WEIGHT),
                                                rel=1e-6)
    # coffee shows plenty of its keypoints there: left as it is
    assert weighed["coffee.png"] == pytest.approx(plain["coffee.png"], rel=1e-6)
