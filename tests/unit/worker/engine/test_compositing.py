"""Tests of worker.engine.compositing: feathering and blending (thesis ch. 5).

The input-contract tests at the end also cover :mod:`worker.engine.seams`, whose output
(labels, edge strength) is what :func:`composite` blends.
"""

from __future__ import annotations

import numpy as np
import pytest

from worker.engine.compositing import composite, feather_weights
from worker.engine.seams import (
    boundary_proximity,
    combined_edge_weight,
    edge_weight,
    path_cost_labels,
    photo_bboxes,
)

H, W = 60, 100
TWO_SITES = np.array([[30.0, 30.0], [30.0, 70.0]])


def _full_weights(weights, shape) -> np.ndarray:
    out = np.zeros((len(weights), *shape))
    for k, (box, weight) in enumerate(weights):
        r0, c0, r1, c1 = box
        out[k, r0:r1, c0:c1] = weight
    return out


# --------------------------------------------------------------------------- feathering


def _two_tiles() -> np.ndarray:
    labels = np.zeros((H, W), dtype=np.int32)
    labels[:, 50:] = 1
    return labels


def test_feather_weights_sum_to_one_and_stay_in_range():
    rng = np.random.default_rng(1)
    labels = rng.integers(0, 4, size=(6, 10)).repeat(10, axis=0).repeat(10, axis=1)
    strength = rng.random(labels.shape)
    weights = feather_weights(labels.astype(np.int32), strength)
    full = _full_weights(weights, labels.shape)
    np.testing.assert_allclose(full.sum(axis=0), 1.0, atol=1e-5)
    assert full.min() >= 0.0
    assert full.max() <= 1.0 + 1e-6


def test_feathering_is_sharper_where_the_edge_is_strong():
    strength = np.zeros((H, W), dtype=np.float32)
    strength[:30] = 1.0
    full = _full_weights(feather_weights(_two_tiles(), strength), (H, W))

    def width(row: int) -> int:
        return int(np.count_nonzero((full[0, row] > 0.05) & (full[0, row] < 0.95)))

    assert width(5) <= 2  # crisp along the edge
    assert width(55) >= 10  # soft in the smooth region
    assert full[0, 55, 45] < 0.95  # the neighbour bleeds in a few pixels away
    assert full[0, 5, 45] > 0.99


def test_feather_windows_are_grown_bounding_boxes_not_full_frames():
    labels = np.zeros((200, 200), dtype=np.int32)
    labels[:, 100:] = 1
    labels[90:110, 90:110] = 2
    weights = feather_weights(labels, np.zeros(labels.shape), radii=(1.0, 4.0))
    r0, c0, r1, c1 = weights[2].bbox
    assert (r0, c0) == (90 - 9, 90 - 9)
    assert (r1, c1) == (110 + 9, 110 + 9)
    assert weights[2].weights.shape == (r1 - r0, c1 - c0)


def test_feather_weights_report_empty_tiles():
    weights = feather_weights(_two_tiles(), np.zeros((H, W)), n_labels=3)
    assert len(weights) == 3
    assert weights[2].weights.size == 0


# --------------------------------------------------------------------------- composite


def test_composite_single_tile_returns_the_photo_exactly():
    rng = np.random.default_rng(2)
    photo = rng.random((H + 13, W + 7, 3))
    canvas = np.zeros((H, W, 3))
    out = composite(
        canvas, [photo], np.array([[-5, -3]]), np.zeros((H, W), dtype=np.int32),
        rng.random((H, W)),
    )
    assert out.dtype == np.float32
    np.testing.assert_array_equal(out, photo[5 : 5 + H, 3 : 3 + W].astype(np.float32))


def test_composite_mask_false_returns_the_canvas():
    rng = np.random.default_rng(3)
    canvas = rng.random((H, W, 3)).astype(np.float32)
    photos = [rng.random((H, W, 3)), rng.random((H, W, 3))]
    out = composite(
        canvas, photos, np.zeros((2, 2), dtype=np.int64), _two_tiles(), np.zeros((H, W)),
        mask=np.zeros((H, W), dtype=bool),
    )
    np.testing.assert_array_equal(out, canvas)


def test_composite_mask_changes_only_the_masked_region_and_its_seam():
    rng = np.random.default_rng(4)
    canvas = rng.random((H, W, 3)).astype(np.float32)
    photo = np.full((H, W, 3), 0.25, dtype=np.float32)
    mask = np.zeros((H, W), dtype=bool)
    mask[:, 60:] = True
    labels = np.where(mask, 0, -1).astype(np.int32)
    out = composite(canvas, [photo], np.array([[0, 0]]), labels, np.zeros((H, W)), mask=mask)
    reach = 2 * 12 + 1
    np.testing.assert_array_equal(out[:, : 60 - reach], canvas[:, : 60 - reach])
    np.testing.assert_allclose(out[:, 60 + reach :], 0.25, atol=1e-6)
    # Across the seam the collage goes over smoothly from the canvas to the photo.
    assert np.abs(out[:, 55:65] - 0.25).max() > 0.01


def test_composite_two_tiles_far_from_the_seam_show_their_photos():
    photos = [np.zeros((H, W, 3)), np.ones((H, W, 3))]
    out = composite(
        np.full((H, W, 3), 0.5), photos, np.zeros((2, 2), dtype=np.int64), _two_tiles(),
        np.zeros((H, W)),
    )
    np.testing.assert_allclose(out[:, :20], 0.0, atol=1e-6)
    np.testing.assert_allclose(out[:, 80:], 1.0, atol=1e-6)
    assert np.all(np.diff(out[30, :, 0]) >= -1e-6)  # monotone transition


def test_composite_drops_photos_that_do_not_cover_a_pixel():
    # Photo 1 only covers columns >= 55: on columns 50-54 of its tile, tile 0's photo
    # (whose soft feather reaches there) fills in; where no photo reaches, the canvas.
    photos = [np.zeros((H, W, 3)), np.ones((H, W - 55, 3))]
    offsets = np.array([[0, 0], [0, 55]])
    canvas = np.full((H, W, 3), 0.5)
    soft = composite(canvas, photos, offsets, _two_tiles(), np.zeros((H, W)))
    np.testing.assert_allclose(soft[:, 50:55], 0.0, atol=1e-6)
    np.testing.assert_allclose(soft[:, 90:], 1.0, atol=1e-6)
    crisp = composite(canvas, photos, offsets, _two_tiles(), np.ones((H, W)))
    np.testing.assert_array_equal(crisp[:, 53:55], 0.5)


def test_inputs_are_not_mutated():
    rng = np.random.default_rng(5)
    canvas = rng.random((H, W, 3))
    photos = [rng.random((H + 4, W + 4, 3)), rng.random((H, W, 3))]
    offsets = np.array([[-2, -2], [0, 0]])
    labels = _two_tiles()
    strength = rng.random((H, W))
    mask = np.ones((H, W), dtype=bool)
    mask[:10] = False
    cost = rng.random((H, W))
    sites = TWO_SITES.copy()
    allowed = photo_bboxes(photos, offsets)
    inputs = [canvas, *photos, offsets, labels, strength, mask, cost, sites, allowed]
    before = [a.copy() for a in inputs]

    composite(canvas, photos, offsets, labels, strength, mask=mask)
    feather_weights(labels, strength)
    path_cost_labels(sites, cost, allowed=allowed, fallback_labels=labels, mask=mask)
    proximity = boundary_proximity(labels, radius=6.0)
    combined_edge_weight(photos, offsets, (H, W), proximity)
    edge_weight(strength)

    for a, b in zip(inputs, before, strict=True):
        np.testing.assert_array_equal(a, b)


# --------------------------------------------------------------------------- exceptions


def test_other_functions_reject_invalid_input():
    labels = _two_tiles()
    with pytest.raises(ValueError, match="luma"):
        edge_weight(np.zeros((4, 4, 3)))
    with pytest.raises(ValueError, match="scales"):
        edge_weight(np.zeros((4, 4)), scales=0)
    with pytest.raises(ValueError, match="corner_iterations"):
        edge_weight(np.zeros((4, 4)), corner_iterations=0)
    with pytest.raises(ValueError, match="corner_radius"):
        edge_weight(np.zeros((4, 4)), corner_radius=1.5)
    with pytest.raises(ValueError, match="radius"):
        boundary_proximity(labels, radius=-1.0)
    with pytest.raises(ValueError, match="labels"):
        boundary_proximity(labels.astype(float), radius=1.0)
    with pytest.raises(ValueError, match="strength"):
        feather_weights(labels, np.zeros((H, W + 1)))
    with pytest.raises(ValueError, match="radii"):
        feather_weights(labels, np.zeros((H, W)), radii=(0.0, 2.0))
    with pytest.raises(ValueError, match="offsets"):
        combined_edge_weight([np.zeros((4, 4, 3))], np.zeros((2, 2)), (H, W), None)
    with pytest.raises(ValueError, match="proximity"):
        combined_edge_weight([np.zeros((4, 4, 3))], np.zeros((1, 2)), (H, W), np.zeros((4, 4)))
    with pytest.raises(ValueError, match="regions"):
        combined_edge_weight([np.zeros((4, 4, 3))], np.zeros((1, 2)), (H, W), None,
                             regions=np.zeros((2, 4), dtype=int))
    with pytest.raises(ValueError, match="regions"):
        combined_edge_weight([np.zeros((4, 4, 3))], np.zeros((1, 2)), (H, W), None,
                             regions=[[0.5, 0, 4, 4]])
    with pytest.raises(ValueError, match="corner_iterations"):
        combined_edge_weight([np.zeros((4, 4, 3))], np.zeros((1, 2)), (H, W), None,
                             corner_iterations=0)
    with pytest.raises(ValueError, match="photos"):
        composite(np.zeros((H, W, 3)), [np.zeros((4, 4))], np.zeros((1, 2)), labels, labels)
    with pytest.raises(ValueError, match="labels"):
        composite(
            np.zeros((H, W, 3)), [np.zeros((4, 4, 3))], np.zeros((1, 2)), labels,
            np.zeros((H, W)),
        )
    with pytest.raises(ValueError, match="strength"):  # checked even when nothing changes
        composite(
            np.zeros((H, W, 3)), [np.zeros((4, 4, 3))], np.zeros((1, 2)), np.zeros_like(labels),
            np.zeros((H, W + 1)), mask=np.zeros((H, W), dtype=bool),
        )
    with pytest.raises(ValueError, match="canvas"):
        composite(np.zeros((H, W)), [], np.zeros((0, 2)), labels, np.zeros((H, W)))


# --------------------------------------------------------------------------- disagreement


def _seam_width(left: float, right: float, disagreement: float | None) -> int:
    """Columns of a two-tile composite (no edges: the widest feather) that are visibly
    a mix of both photos (more than 10% of the way from either)."""
    photos = [np.full((H, 50 + 20, 3), left, np.float32), np.full((H, 50 + 20, 3), right,
                                                                  np.float32)]
    offsets = np.array([[0, 0], [0, 30]])
    out = composite(np.zeros((H, W, 3), np.float32), photos, offsets, _two_tiles(),
                    np.zeros((H, W), np.float32), radii=(1.0, 4.0, 12.0),
                    disagreement=disagreement)
    row = out[H // 2, :, 0]
    lo, hi = min(left, right), max(left, right)
    mixed = (row > lo + 0.1 * (hi - lo)) & (row < hi - 0.1 * (hi - lo))
    return int(mixed.sum())


def test_mismatched_neighbours_get_a_crisp_seam_not_a_double_exposure() -> None:
    wide = _seam_width(0.2, 0.8, None)
    crisp = _seam_width(0.2, 0.8, 0.06)
    assert wide >= 12  # the thesis's soft blend over a smooth region
    assert crisp <= wide / 3


def test_neighbours_that_agree_keep_the_soft_feather() -> None:
    assert _seam_width(0.50, 0.52, 0.06) >= 0.8 * _seam_width(0.50, 0.52, None)
