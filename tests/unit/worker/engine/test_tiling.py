"""Tests of worker.engine.tiling: centroidal Voronoi tilings and tile counts (thesis 4.2)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from worker.engine.tiling import Tiling, centroidal_voronoi, tile_counts

SHAPE = (90, 120)


def _ramp_density(shape: tuple[int, int] = SHAPE) -> np.ndarray:
    _, cols = np.indices(shape)
    return 1.0 + 3.0 * cols / shape[1]


def _mass_centroids(tiling: Tiling, density: np.ndarray) -> np.ndarray:
    flat = tiling.labels.ravel()
    rows, cols = np.indices(density.shape)
    mass = np.bincount(flat, weights=density.ravel(), minlength=tiling.n_tiles)
    sum_r = np.bincount(flat, weights=(density * rows).ravel(), minlength=tiling.n_tiles)
    sum_c = np.bincount(flat, weights=(density * cols).ravel(), minlength=tiling.n_tiles)
    return np.column_stack([sum_r / mass, sum_c / mass])


# --------------------------------------------------------------------------- shape, smoke


def test_shapes_and_dtypes():
    tiling = centroidal_voronoi(np.ones(SHAPE), 12, rng=0)
    assert tiling.labels.shape == SHAPE
    assert tiling.labels.dtype == np.int32
    assert tiling.sites.dtype == np.float64
    assert tiling.sites.shape == (tiling.n_tiles, 2)
    assert tiling.shape == SHAPE


def test_labels_are_exactly_zero_to_k_minus_one_and_non_empty():
    tiling = centroidal_voronoi(_ramp_density(), 17, rng=1)
    assert tiling.n_tiles == 17
    np.testing.assert_array_equal(np.unique(tiling.labels), np.arange(17))
    assert np.all(tiling.areas() > 0)


@pytest.mark.parametrize("seed", range(12))
def test_tiny_images_never_leave_empty_labels(seed):
    # Sites crowd into few pixels here, so cells can come out empty and must be dropped.
    rng = np.random.default_rng(seed)
    density = rng.random((3, 4))
    tiling = centroidal_voronoi(density, 12, rng=seed)
    k = tiling.n_tiles
    assert 1 <= k <= 12
    np.testing.assert_array_equal(np.unique(tiling.labels), np.arange(k))
    assert tiling.sites.shape == (k, 2)
    # Labels are the nearest-site partition of the returned sites.
    rows, cols = np.indices(density.shape)
    _, nearest = cKDTree(tiling.sites).query(np.column_stack([rows.ravel(), cols.ravel()]))
    np.testing.assert_array_equal(tiling.labels.ravel(), nearest)


def test_labels_are_the_nearest_site_partition():
    tiling = centroidal_voronoi(_ramp_density(), 9, rng=3)
    rows, cols = np.indices(SHAPE)
    dist, _ = cKDTree(tiling.sites).query(np.column_stack([rows.ravel(), cols.ravel()]))
    own = tiling.sites[tiling.labels.ravel()]
    own_dist = np.hypot(own[:, 0] - rows.ravel(), own[:, 1] - cols.ravel())
    np.testing.assert_allclose(own_dist, dist, atol=1e-9)


@pytest.mark.parametrize(("shape", "n_tiles"), [((400, 600), 12), ((300, 500), 300)])
def test_large_tilings_label_every_pixel_by_its_nearest_site(shape, n_tiles):
    # Reference: a k-d tree query per pixel; large cells are labelled block by block.
    tiling = centroidal_voronoi(_ramp_density(shape), n_tiles, rng=5, iterations=2)
    rows, cols = np.indices(shape)
    _, nearest = cKDTree(tiling.sites).query(np.column_stack([rows.ravel(), cols.ravel()]))
    np.testing.assert_array_equal(tiling.labels.ravel(), nearest)


def test_density_with_fewer_positive_pixels_than_tiles():
    density = np.zeros(SHAPE)
    density[40, 60] = 1.0
    tiling = centroidal_voronoi(density, 6, rng=0)
    assert tiling.n_tiles == 6
    np.testing.assert_array_equal(np.unique(tiling.labels), np.arange(6))


def test_single_tile_covers_everything():
    tiling = centroidal_voronoi(_ramp_density(), 1, rng=0)
    assert tiling.n_tiles == 1
    assert np.all(tiling.labels == 0)


def test_input_not_mutated():
    density = _ramp_density()
    before = density.copy()
    centroidal_voronoi(density, 8, rng=0)
    np.testing.assert_array_equal(density, before)


# --------------------------------------------------------------------------- reproducibility


def test_same_seed_same_tiling_different_seed_different():
    density = _ramp_density()
    first = centroidal_voronoi(density, 15, rng=42)
    again = centroidal_voronoi(density, 15, rng=42)
    other = centroidal_voronoi(density, 15, rng=43)
    np.testing.assert_array_equal(first.labels, again.labels)
    np.testing.assert_array_equal(first.sites, again.sites)
    assert not np.array_equal(first.labels, other.labels)


def test_generator_is_accepted():
    density = _ramp_density()
    a = centroidal_voronoi(density, 10, rng=np.random.default_rng(5))
    b = centroidal_voronoi(density, 10, rng=5)
    np.testing.assert_array_equal(a.sites, b.sites)


# --------------------------------------------------------------------------- Lloyd properties


def test_sites_are_near_the_mass_centroids_of_their_cells_after_lloyd():
    density = _ramp_density()
    scale = np.sqrt(SHAPE[0] * SHAPE[1] / 15)  # typical tile diameter
    before = centroidal_voronoi(density, 15, rng=7, iterations=0)
    after = centroidal_voronoi(density, 15, rng=7)
    error_before = np.hypot(*(_mass_centroids(before, density) - before.sites).T).max()
    error_after = np.hypot(*(_mass_centroids(after, density) - after.sites).T).max()
    assert error_after < 0.15 * scale
    assert error_after < 0.3 * error_before


def test_more_sites_where_density_is_higher():
    density = np.ones(SHAPE)
    density[:, : SHAPE[1] // 2] = 10.0
    tiling = centroidal_voronoi(density, 40, rng=0)
    left = np.count_nonzero(tiling.sites[:, 1] < SHAPE[1] / 2)
    # A converged CVT puts sqrt(10) times as many sites on the left (76%).
    assert left >= 0.65 * tiling.n_tiles


def test_uniform_density_gives_roughly_equal_areas():
    for seed in range(3):
        areas = centroidal_voronoi(np.ones(SHAPE), 20, rng=seed).areas()
        assert areas.max() / areas.min() < 3.5


def test_full_resolution_iterations_match_downsampled_ones_closely():
    density = _ramp_density()
    coarse = centroidal_voronoi(density, 8, rng=2, label_scale=0.5)
    fine = centroidal_voronoi(density, 8, rng=2, label_scale=1.0)
    assert np.abs(coarse.sites - fine.sites).max() < 3.0


# --------------------------------------------------------------------------- helpers


def test_areas_bboxes_centroids_against_brute_force():
    tiling = centroidal_voronoi(_ramp_density(), 7, rng=4)
    assert tiling.areas().sum() == SHAPE[0] * SHAPE[1]
    boxes = tiling.bboxes()
    centroids = tiling.centroids()
    for k in range(tiling.n_tiles):
        rows, cols = np.nonzero(tiling.labels == k)
        assert tuple(boxes[k]) == (rows.min(), cols.min(), rows.max() + 1, cols.max() + 1)
        np.testing.assert_allclose(centroids[k], (rows.mean(), cols.mean()))
        assert tiling.areas()[k] == rows.size


def test_tiling_rejects_bad_shapes():
    with pytest.raises(ValueError, match="sites"):
        Tiling(sites=np.zeros((3, 3)), labels=np.zeros((4, 4), dtype=np.int32))
    with pytest.raises(ValueError, match="labels"):
        Tiling(sites=np.zeros((3, 2)), labels=np.zeros(4, dtype=np.int32))


# --------------------------------------------------------------------------- tile counts


def test_tile_counts_thesis_numbers():
    # About 10 tiles for 640x480 at level 0, 4-6 times as many per further level.
    assert tile_counts((480, 640), initial_tiles=10, growth=5, levels=3) == [10, 50, 250]
    assert tile_counts((480, 640, 3), initial_tiles=10, growth=4, levels=2) == [10, 40]


def test_tile_counts_scale_with_area_and_floor_at_one():
    assert tile_counts((960, 1280), initial_tiles=10, growth=5, levels=2) == [40, 200]
    assert tile_counts((10, 10), initial_tiles=10, growth=2, levels=3) == [1, 2, 4]


def test_tile_counts_are_capped_at_the_pixel_count():
    assert tile_counts((4, 4), initial_tiles=1e6, growth=6, levels=2) == [16, 16]


# --------------------------------------------------------------------------- exceptions


@pytest.mark.parametrize(
    ("density", "n_tiles", "kwargs", "name"),
    [
        (np.ones((4, 4, 3)), 2, {}, "density"),
        (np.ones((0, 4)), 1, {}, "density"),
        (np.full((4, 4), np.nan), 2, {}, "density"),
        (-np.ones((4, 4)), 2, {}, "density"),
        (np.zeros((4, 4)), 2, {}, "density"),
        (np.ones((4, 4)), 0, {}, "n_tiles"),
        (np.ones((4, 4)), 17, {}, "n_tiles"),
        (np.ones((4, 4)), 2.5, {}, "n_tiles"),
        (np.ones((4, 4)), 2, {"iterations": -1}, "iterations"),
        (np.ones((4, 4)), 2, {"label_scale": 0.0}, "label_scale"),
        (np.ones((4, 4)), 2, {"label_scale": 1.5}, "label_scale"),
    ],
)
def test_centroidal_voronoi_rejects_invalid_input(density, n_tiles, kwargs, name):
    with pytest.raises(ValueError, match=name):
        centroidal_voronoi(density, n_tiles, **kwargs)


@pytest.mark.parametrize(
    ("shape", "kwargs", "name"),
    [
        ((0, 10), {"initial_tiles": 10, "growth": 5, "levels": 2}, "shape"),
        ((10,), {"initial_tiles": 10, "growth": 5, "levels": 2}, "shape"),
        ((10, 10), {"initial_tiles": 0, "growth": 5, "levels": 2}, "initial_tiles"),
        ((10, 10), {"initial_tiles": 10, "growth": 0.5, "levels": 2}, "growth"),
        ((10, 10), {"initial_tiles": 10, "growth": 5, "levels": 0}, "levels"),
    ],
)
def test_tile_counts_rejects_invalid_input(shape, kwargs, name):
    with pytest.raises(ValueError, match=name):
        tile_counts(shape, **kwargs)
