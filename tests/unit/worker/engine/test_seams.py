"""Tests of worker.engine.seams: seam costs and path-cost Voronoi (thesis ch. 5)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from scipy.spatial import cKDTree
from skimage import data

from worker.engine.features import corner_map, gradient_magnitude
from worker.engine.seams import (
    boundary_proximity,
    combined_edge_weight,
    edge_weight,
    path_cost_labels,
    photo_bboxes,
)

H, W = 60, 100
TWO_SITES = np.array([[30.0, 30.0], [30.0, 70.0]])


def _boundary_columns(labels: np.ndarray) -> set[int]:
    """Columns ``c`` with ``labels[:, c] != labels[:, c + 1]`` on some row."""
    return {int(c) for c in np.nonzero(np.diff(labels, axis=1))[1]}


def _step_photo(shape=(H + 20, W + 20), column=50) -> np.ndarray:
    photo = np.full((*shape, 3), 0.1, dtype=np.float32)
    photo[:, column:] = 0.9
    return photo


# --------------------------------------------------------------------------- edge weights


def test_edge_weight_is_high_on_object_edges_and_low_on_texture():
    rng = np.random.default_rng(0)
    luma = np.zeros((80, 160), dtype=np.float32)
    luma[:, 120:] = 1.0
    luma[10:70, 10:80] = 0.3 + 0.4 * (rng.random((60, 70)) > 0.5)  # binary noise texture
    e = edge_weight(luma)
    assert e.shape == luma.shape
    assert e.dtype == np.float32
    assert e.min() >= 0.0
    assert e.max() <= 1.0
    edge_peak = e[20:60, 115:125].max(axis=1).min()
    assert edge_peak > 0.5
    assert e[20:60, 20:70].mean() < 0.05 * edge_peak  # texture edges removed
    assert e[20:60, 140:].max() < 0.05  # flat


def test_edge_weight_multiscale_sum_of_scales():
    luma = np.zeros((64, 64), dtype=np.float32)
    luma[:, 32:] = 1.0
    one = edge_weight(luma, scales=1)
    three = edge_weight(luma, scales=3)
    # The coarse scales spread the edge wider than the finest scale alone.
    assert np.count_nonzero(three[32] > 0.05) > np.count_nonzero(one[32] > 0.05)


def test_boundary_proximity_is_one_on_boundaries_and_falls_off():
    labels = np.zeros((H, W), dtype=np.int32)
    labels[:, 50:] = 1
    v = boundary_proximity(labels, radius=8.0)
    assert v.dtype == np.float32
    np.testing.assert_allclose(v[:, 49:51], 1.0, atol=1e-5)
    profile = v[30, 50:]
    assert np.all(np.diff(profile) <= 1e-7)
    assert profile[20] < 0.05
    assert v.min() >= 0.0
    assert v.max() <= 1.0
    assert np.all(boundary_proximity(np.zeros((5, 5), dtype=np.int32), radius=3.0) == 0)


def test_boundary_proximity_junctions_are_clipped_to_one():
    labels = np.zeros((40, 40), dtype=np.int32)
    labels[:, 20:] = 1
    labels[20:, :] += 2
    v = boundary_proximity(labels, radius=6.0)
    assert v.max() == pytest.approx(1.0)
    assert v[19:21, 19:21].min() == pytest.approx(1.0)


def test_combined_edge_weight_pastes_at_offset_and_takes_the_maximum():
    photo = _step_photo(shape=(40, 60), column=20)
    one = combined_edge_weight([photo], np.array([[5, 10]]), (H, W), None)
    assert one.shape == (H, W)
    assert 28 <= int(np.argmax(one[20])) <= 31  # edge at photo column 20 -> canvas column 30
    assert np.all(one[:5] == 0)  # not covered
    assert np.all(one[:, :10] == 0)
    # A second, edge-free photo over the same place does not lower the maximum.
    flat = np.full((40, 60, 3), 0.5, dtype=np.float32)
    both = combined_edge_weight([photo, flat], np.array([[5, 10], [5, 10]]), (H, W), None)
    np.testing.assert_allclose(both, one, atol=1e-6)
    # The proximity weights it.
    proximity = np.full((H, W), 0.5, dtype=np.float32)
    half = combined_edge_weight([photo], np.array([[5, 10]]), (H, W), proximity)
    np.testing.assert_allclose(half, 0.5 * one, atol=1e-6)


def test_combined_edge_weight_is_the_same_bit_for_bit_on_any_number_of_threads():
    rng = np.random.default_rng(5)
    photos = [_step_photo(shape=(int(rng.integers(20, 60)), int(rng.integers(20, 80))),
                          column=int(rng.integers(5, 19))) for _ in range(11)]
    offsets = rng.integers(-20, 60, size=(11, 2))
    serial = combined_edge_weight(photos, offsets, (H, W), None, threads=1)
    assert serial.max() > 0.1
    for threads in (2, 3, 8):
        np.testing.assert_array_equal(
            combined_edge_weight(photos, offsets, (H, W), None, threads=threads), serial)
    with pytest.raises(ValueError, match="threads"):
        combined_edge_weight(photos, offsets, (H, W), None, threads=0)


def test_combined_edge_weight_clips_photos_outside_the_canvas():
    photo = _step_photo(shape=(100, 200), column=80)
    e = combined_edge_weight([photo], np.array([[-30, -40]]), (H, W), None)
    assert 38 <= int(np.argmax(e[30])) <= 41
    far = combined_edge_weight([photo], np.array([[500, 500]]), (H, W), None)
    assert np.all(far == 0)


def _full_resolution_edge_weight(luma: np.ndarray, iterations: int) -> np.ndarray:
    """Reference: eq 5.1 with every scale's corner map at full resolution."""
    total = np.zeros(luma.shape, dtype=np.float32)
    for i in range(3):
        xi = gradient_magnitude(luma, 2.0**i)
        total += np.clip(corner_map(xi, 3 * 2**i, max_iterations=iterations), 0.0, 1.0)
    return total / 3.0


@pytest.mark.parametrize("column", [60, 61, 62, 63])
def test_coarse_scales_match_the_full_resolution_operator_on_a_step(column):
    # Every phase of the edge against the 2 x 2 and 4 x 4 blocks of the coarse scales.
    luma = np.full((96, 128), 0.2, dtype=np.float32)
    luma[:, column:] = 0.8
    luma = cv2.GaussianBlur(luma, (0, 0), 0.7)
    fast = edge_weight(luma)
    reference = _full_resolution_edge_weight(luma, iterations=8)
    profile, expected = fast[48, 30:100], reference[48, 30:100]
    assert abs(int(np.argmax(profile)) - int(np.argmax(expected))) <= 1
    assert profile.max() == pytest.approx(expected.max(), rel=0.1)
    # The weight across the edge (what a path pays to cross it): the coarse scales lose
    # part of the ridge's flanks when the edge lies on a block boundary (columns 60, 62).
    assert profile.sum() == pytest.approx(expected.sum(), rel=0.2)


def test_edge_weight_on_a_photo_correlates_with_the_full_resolution_operator():
    luma = cv2.resize(data.astronaut(), (200, 200), interpolation=cv2.INTER_AREA)
    luma = (luma @ np.array([0.299, 0.587, 0.114]) / 255.0).astype(np.float32)
    fast = edge_weight(luma, corner_iterations=3)
    reference = _full_resolution_edge_weight(luma, iterations=3)
    assert np.corrcoef(fast.ravel(), reference.ravel())[0, 1] > 0.95
    assert fast.mean() == pytest.approx(reference.mean(), rel=0.15)


def test_more_corner_iterations_fold_more_texture_away():
    rng = np.random.default_rng(0)
    luma = np.zeros((80, 160), dtype=np.float32)
    luma[:, 120:] = 1.0
    luma[10:70, 10:80] = 0.3 + 0.4 * (rng.random((60, 70)) > 0.5)
    residue = []
    for iterations in (1, 2, 3, 4):
        e = edge_weight(luma, corner_iterations=iterations)
        assert e[20:60, 115:125].max(axis=1).min() > 0.5  # the object edge stays
        residue.append(float(e[20:60, 20:70].mean()))
    assert residue == sorted(residue, reverse=True)
    assert residue[-1] < 0.5 * residue[0]


def test_edge_weight_of_tiny_images():
    for shape in [(1, 1), (2, 3), (5, 4), (7, 9)]:
        e = edge_weight(np.random.default_rng(1).random(shape))
        assert e.shape == shape
        assert e.dtype == np.float32
        assert np.all(np.isfinite(e))
        assert e.min() >= 0.0
        assert e.max() <= 1.0


def test_regions_covering_the_photos_change_nothing():
    rng = np.random.default_rng(6)
    photos = [_step_photo(shape=(50, 70), column=30), rng.random((40, 60, 3))]
    offsets = np.array([[-5, 0], [20, 45]])
    plain = combined_edge_weight(photos, offsets, (H, W), None)
    everywhere = np.array([[-100, -100, 200, 200], [-100, -100, 200, 200]])
    np.testing.assert_allclose(
        combined_edge_weight(photos, offsets, (H, W), None, regions=everywhere), plain,
        atol=1e-6,
    )


def test_regions_keep_each_photo_to_its_box():
    photo = _step_photo(shape=(H, W), column=70)  # edge at canvas column 70
    flat = np.full((H, W, 3), 0.5, dtype=np.float32)
    offsets = np.zeros((2, 2), dtype=np.int64)
    plain = combined_edge_weight([photo, flat], offsets, (H, W), None)
    assert plain[:, 68:72].max() > 0.5
    # The step photo restricted to the left half: its edge is no longer in the map.
    left = np.array([[0, 0, H, 50], [0, 0, H, W]])
    cut = combined_edge_weight([photo, flat], offsets, (H, W), None, regions=left)
    assert np.all(cut[:, 50:] == 0)
    # Restricted to a box around its edge: the same values there (the coarse scales keep
    # the photo's block grid), nothing elsewhere.
    around = np.array([[10, 55, 50, 85], [0, 0, 0, 0]])  # the flat photo gets an empty box
    box = combined_edge_weight([photo, flat], offsets, (H, W), None, regions=around)
    np.testing.assert_allclose(box[10:50, 55:85], plain[10:50, 55:85], atol=1e-3)
    assert np.all(box[:10] == 0)
    assert np.all(box[:, :55] == 0)


# --------------------------------------------------------------------------- path cost


def test_path_cost_boundary_follows_a_planted_edge():
    cost = np.zeros((H, W))
    cost[:, 39:42] = 1.0  # strong vertical edge centred on column 40, off the bisector (50)
    plain = path_cost_labels(TWO_SITES, np.zeros((H, W)))
    carved = path_cost_labels(TWO_SITES, cost)
    assert _boundary_columns(plain) <= {49, 50}
    assert _boundary_columns(carved) <= {39, 40, 41}
    assert np.all(carved[:, :39] == 0)
    assert np.all(carved[:, 42:] == 1)


@pytest.mark.parametrize("factor", [2, 3])
def test_downsampled_path_cost_follows_the_edge_within_its_factor(factor):
    cost = np.zeros((H, W))
    cost[:, 39:42] = 1.0
    carved = path_cost_labels(TWO_SITES, cost, downsample=factor)
    assert carved.shape == (H, W) and carved.dtype == np.int32
    assert _boundary_columns(carved) <= set(range(39 - factor, 42 + factor))
    plain = path_cost_labels(TWO_SITES, np.zeros((H, W)), downsample=factor)
    assert _boundary_columns(plain) <= set(range(49 - factor, 51 + factor))
    # masks and fallbacks still hold at full resolution
    mask = np.zeros((H, W), bool)
    mask[:, 20:80] = True
    fallback = np.zeros((H, W), np.int32)
    inside = path_cost_labels(TWO_SITES, cost, mask=mask, fallback_labels=fallback,
                              downsample=factor)
    assert np.all(inside[~mask] == -1) and np.all(inside[mask] >= 0)
    with pytest.raises(ValueError, match="downsample"):
        path_cost_labels(TWO_SITES, cost, downsample=0)


def test_cheap_line_does_not_attract_the_boundary():
    # The opposite direction: a low-cost valley must NOT pull the boundary (regions grow
    # fast along it, they do not stop there).
    cost = np.full((H, W), 1.0)
    cost[:, 39:42] = 0.0
    labels = path_cost_labels(TWO_SITES, cost)
    assert not _boundary_columns(labels) & {39, 40, 41}


def test_end_to_end_boundary_moves_to_the_photo_edge():
    voronoi = np.zeros((H, W), dtype=np.int32)
    voronoi[:, 50:] = 1
    photo = _step_photo(column=50)  # edge at canvas column 40 once placed at (-10, -10)
    offsets = np.array([[-10, -10], [-10, -10]])
    proximity = boundary_proximity(voronoi, radius=24.0)
    e_final = combined_edge_weight([photo, photo], offsets, (H, W), proximity)
    labels = path_cost_labels(TWO_SITES, e_final)
    assert _boundary_columns(labels) <= {38, 39, 40, 41}


def test_uniform_cost_equals_the_plain_voronoi_partition():
    # Sites on an axis-aligned grid with odd spacing: no ties, and the 8-connected path
    # metric orders them exactly as the Euclidean one does.
    rows, cols = np.meshgrid([10.0, 31.0, 52.0], [12.0, 45.0, 78.0], indexing="ij")
    sites = np.column_stack([rows.ravel(), cols.ravel()])
    labels = path_cost_labels(sites, np.full((H, W), 0.3))
    grid_r, grid_c = np.indices((H, W))
    _, nearest = cKDTree(sites).query(np.column_stack([grid_r.ravel(), grid_c.ravel()]))
    np.testing.assert_array_equal(labels.ravel(), nearest)


def test_uniform_cost_nearly_equals_voronoi_for_random_sites():
    rng = np.random.default_rng(3)
    sites = np.rint(rng.uniform([0, 0], [H - 1, W - 1], size=(12, 2)))
    labels = path_cost_labels(sites, np.zeros((H, W)))
    grid_r, grid_c = np.indices((H, W))
    _, nearest = cKDTree(sites).query(np.column_stack([grid_r.ravel(), grid_c.ravel()]))
    assert np.mean(labels.ravel() == nearest) > 0.95
    assert labels.dtype == np.int32


def test_mask_leaves_outside_pixels_at_minus_one_and_keeps_paths_inside():
    # Two mask regions separated by a gap: site 1 sits just across the gap, yet it cannot
    # reach the left region, which all goes to site 0.
    mask = np.zeros((H, W), dtype=bool)
    mask[:, :45] = True
    mask[:, 50:] = True
    sites = np.array([[30.0, 2.0], [30.0, 52.0]])
    labels = path_cost_labels(sites, np.zeros((H, W)), mask=mask)
    assert np.all(labels[:, 45:50] == -1)
    assert np.all(labels[:, :45] == 0)
    assert np.all(labels[:, 50:] == 1)


def test_sites_outside_the_mask_grow_nothing():
    mask = np.zeros((H, W), dtype=bool)
    mask[:, :50] = True
    labels = path_cost_labels(TWO_SITES, np.zeros((H, W)), mask=mask)
    assert np.all(labels[:, :50] == 0)
    assert np.all(labels[:, 50:] == -1)


def test_allowed_boxes_force_the_fallback_label():
    fallback = np.full((H, W), 7, dtype=np.int32)
    allowed = np.array([[0, 0, H, W], [0, 60, H, W]])  # photo 1 covers columns >= 60 only
    labels = path_cost_labels(
        TWO_SITES, np.zeros((H, W)), allowed=allowed, fallback_labels=fallback
    )
    plain = path_cost_labels(TWO_SITES, np.zeros((H, W)))
    outside = (plain == 1) & (np.arange(W)[None, :] < 60)
    assert outside.any()
    assert np.all(labels[outside] == 7)
    np.testing.assert_array_equal(labels[~outside], plain[~outside])


def test_unreachable_mask_pixels_take_the_fallback():
    mask = np.zeros((H, W), dtype=bool)
    mask[:, :45] = True
    mask[:, 50:] = True
    fallback = np.full((H, W), 3, dtype=np.int32)
    sites = np.array([[30.0, 2.0]])
    labels = path_cost_labels(sites, np.zeros((H, W)), mask=mask, fallback_labels=fallback)
    assert np.all(labels[:, :45] == 0)
    assert np.all(labels[:, 45:50] == -1)
    assert np.all(labels[:, 50:] == 3)


def test_photo_bboxes():
    photos = [np.zeros((10, 20, 3)), np.zeros((5, 6, 3))]
    boxes = photo_bboxes(photos, np.array([[-3, 4], [7, -1]]))
    np.testing.assert_array_equal(boxes, [[-3, 4, 7, 24], [7, -1, 12, 5]])


# --------------------------------------------------------------------------- exceptions


def test_path_cost_labels_rejects_invalid_input():
    cost = np.zeros((H, W))
    with pytest.raises(ValueError, match="sites"):
        path_cost_labels(np.zeros((2, 3)), cost)
    with pytest.raises(ValueError, match="cost"):
        path_cost_labels(TWO_SITES, -np.ones((H, W)))
    with pytest.raises(ValueError, match="cost"):
        path_cost_labels(TWO_SITES, np.full((H, W), np.inf))
    with pytest.raises(ValueError, match="fallback_labels"):
        path_cost_labels(TWO_SITES, cost, allowed=np.zeros((2, 4), dtype=int))
    with pytest.raises(ValueError, match="allowed"):
        path_cost_labels(
            TWO_SITES, cost, allowed=np.zeros((3, 4), dtype=int),
            fallback_labels=np.zeros((H, W), dtype=np.int32),
        )
    with pytest.raises(ValueError, match="mask"):
        path_cost_labels(TWO_SITES, cost, mask=np.ones((H, W + 1), dtype=bool))
    with pytest.raises(ValueError, match="base_cost"):
        path_cost_labels(TWO_SITES, cost, base_cost=0.0)
    with pytest.raises(ValueError, match="connectivity"):
        path_cost_labels(TWO_SITES, cost, connectivity=6)
