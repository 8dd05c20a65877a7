"""Properties of the chapter-3 feature maps."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from worker.engine.features import (
    corner_map,
    edge_maps,
    median_filter,
    salience_map,
    texture_contrast,
    texture_contrast_multiscale,
)

SIZE = 128
INNER = (slice(16, -16), slice(16, -16))


def noise_texture(contrast: float, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.clip(0.5 + contrast * rng.standard_normal((SIZE, SIZE)), 0, 1).astype(np.float32)


def step_edge() -> np.ndarray:
    image = np.zeros((SIZE, SIZE), np.float32)
    image[:, SIZE // 2 :] = 1.0
    return image


def square() -> np.ndarray:
    image = np.zeros((SIZE, SIZE), np.float32)
    image[32:96, 32:96] = 1.0
    return image


@pytest.mark.parametrize("radius", [1, 2, 4, 8, 12])
def test_median_filter_matches_float_median_within_quantisation(radius: int) -> None:
    rng = np.random.default_rng(radius)
    image = ndimage.gaussian_filter(rng.random((96, 120)), 2).astype(np.float32)
    ours = median_filter(image, radius)
    reference = ndimage.median_filter(image, size=2 * radius + 1, mode="nearest")
    step = (image.max() - image.min()) / 255.0
    assert np.abs(ours - reference).max() <= step + 1e-6


def test_median_filter_does_not_mutate_and_keeps_dtype() -> None:
    image = noise_texture(0.1)
    before = image.copy()
    out = median_filter(image, 6)
    assert out.dtype == np.float32
    np.testing.assert_array_equal(image, before)


def test_texture_contrast_uniform_over_stationary_texture() -> None:
    tau = texture_contrast(noise_texture(0.1), 4)[INNER]
    assert tau.std() / tau.mean() < 0.25


def test_texture_contrast_grows_with_contrast() -> None:
    means = [texture_contrast(noise_texture(a), 4)[INNER].mean() for a in (0.03, 0.06, 0.12)]
    assert means[0] < means[1] < means[2]
    # roughly proportional: doubling the contrast roughly doubles tau
    assert 1.6 < means[2] / means[1] < 2.4


def test_texture_contrast_not_raised_along_step_edge() -> None:
    tau = texture_contrast(step_edge(), 4)
    assert tau.max() < 0.02
    assert texture_contrast(noise_texture(0.05), 4)[INNER].mean() > 10 * tau.max() + 0.01


def test_multiscale_texture_contrast_has_finer_terms() -> None:
    texture = noise_texture(0.1)
    single = texture_contrast(texture, 6)
    multi = texture_contrast_multiscale(texture, 6, terms=3)
    # terms are non-negative and added: the sum exceeds its first term but stays uniform
    assert (multi >= single - 1e-6).all()
    assert multi[INNER].mean() > single[INNER].mean()
    assert multi[INNER].std() / multi[INNER].mean() < 0.25
    assert texture_contrast_multiscale(step_edge(), 6).max() < 0.05


def test_corner_map_zero_on_flat_and_texture_positive_at_corners() -> None:
    flat = np.full((SIZE, SIZE), 0.4, np.float32)
    assert np.abs(corner_map(flat, 4)).max() == 0.0
    textured = corner_map(noise_texture(0.1), 4)[INNER]
    corners = corner_map(square(), 4)
    corner_values = corners[[32, 32, 95, 95], [32, 95, 32, 95]]
    assert (corner_values > 0.5).all()
    assert textured.mean() < 0.1 * corner_values.min()
    # along a straight side, away from the corners, nothing is left
    assert corners[64, 28:36].max() < 0.05


def test_edge_map_low_on_step_high_far_and_in_texture() -> None:
    maps = edge_maps(step_edge(), [8, 4, 2], floor=0.1)
    assert maps.shape == (3, SIZE, SIZE)
    assert (maps[:, :, SIZE // 2 - 1 : SIZE // 2 + 1] < 0.35).all()
    assert (maps[:, 32:96, :10] > 0.95).all()
    textured = edge_maps(noise_texture(0.2), [8, 4, 2], floor=0.1)
    assert textured[(slice(None), *INNER)].mean() > 0.95
    assert maps.min() >= 0.1 - 1e-6
    assert maps.max() <= 1.0 + 1e-6


def test_edge_map_finer_levels_keep_coarser_edges() -> None:
    maps = edge_maps(step_edge(), [8, 4, 2])
    # coarse-to-fine product: a finer level is never higher than the coarser one (eq 3.9)
    unspread = edge_maps(step_edge(), [8, 4, 2], spread=0.0)
    assert (np.diff(unspread, axis=0) <= 1e-5).all()
    assert maps[-1, :, SIZE // 2].mean() <= maps[0, :, SIZE // 2].mean() + 1e-6


def test_salience_has_floor_and_peaks_at_corners() -> None:
    sal = salience_map(square(), 4, floor=0.2)
    assert sal.min() == pytest.approx(0.2, abs=1e-6)
    assert sal[32, 32] > 0.8
    assert sal[64, 64] == pytest.approx(0.2, abs=1e-3)


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: median_filter(np.zeros((4, 4, 3), np.float32), 2), "2-D"),
        (lambda: median_filter(np.zeros((4, 4), np.float32), -1), "radius"),
        (lambda: texture_contrast(np.zeros((4, 4), np.float32), 2, iterations=0), "iterations"),
        (lambda: edge_maps(np.zeros((4, 4), np.float32), []), "radii"),
        (lambda: edge_maps(np.zeros((4, 4), np.float32), [2], floor=1.5), "floor"),
        (lambda: salience_map(np.zeros((4, 4), np.float32), 2, floor=-0.1), "floor"),
    ],
)
def test_invalid_arguments_are_named(call, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        call()
