"""Error accounting and the choice of tiles to refine."""

from __future__ import annotations

import numpy as np
import pytest

from worker.engine.refine import error_density, error_map, select_active


def _labels() -> np.ndarray:
    # 8 vertical stripes of 8 columns each, 16 rows
    return np.repeat(np.arange(8), 8)[None, :].repeat(16, axis=0)


def test_error_density_is_mean_error_per_tile() -> None:
    labels = _labels()
    error = labels.astype(np.float32) * 0.1
    np.testing.assert_allclose(error_density(error, labels, 8), np.arange(8) * 0.1, atol=1e-6)


def test_select_active_takes_the_worst_fraction_exactly() -> None:
    density = np.array([0.5, 0.1, 0.9, 0.3, 0.7, 0.2, 0.8, 0.4])
    np.testing.assert_array_equal(select_active(density, 0.25), [2, 6])
    np.testing.assert_array_equal(select_active(density, 0.5), [0, 2, 4, 6])
    # never more than the fraction, even when it does not divide evenly
    assert len(select_active(density, 0.3)) == 2
    assert len(select_active(density, 0.0)) == 0


def test_perfect_collage_activates_nothing() -> None:
    rng = np.random.default_rng(1)
    target = rng.random((16, 64, 3)).astype(np.float32)
    sal = np.ones((16, 64), np.float32)
    err = error_map(target, target, sal, sal)
    assert err.max() == 0
    assert len(select_active(error_density(err, _labels(), 8), 0.25)) == 0


def test_error_map_weights_salience_and_edges() -> None:
    target = np.zeros((4, 4, 3), np.float32)
    collage = target.copy()
    collage[..., 0] = 0.5
    collage[..., 1] = 0.2
    sal = np.full((4, 4), 0.5, np.float32)
    edge = np.ones((4, 4), np.float32)
    edge[0] = 0.1
    err = error_map(collage, target, sal, edge, w_luminance=1.0, w_chroma=0.5)
    np.testing.assert_allclose(err[1], (0.5 + 0.5 * 0.2) * 0.5)
    np.testing.assert_allclose(err[0], (0.5 + 0.5 * 0.2) * 0.5 * 0.1, rtol=1e-5)


def test_refinement_targets_the_badly_matched_tiles() -> None:
    labels = _labels()
    rng = np.random.default_rng(2)
    target = rng.random((16, 64, 3)).astype(np.float32)
    collage = target.copy()
    collage[:, 16:24] += 0.4  # tile 2 badly matched
    collage[:, 48:56] += 0.2  # tile 6 less badly
    ones = np.ones((16, 64), np.float32)
    active = select_active(error_density(error_map(collage, target, ones, ones), labels, 8), 0.25)
    np.testing.assert_array_equal(active, [2, 6])
    with pytest.raises(ValueError, match="fraction"):
        select_active(np.zeros(3), 1.5)


def test_the_structure_error_finds_a_lost_shape_not_a_different_texture() -> None:
    """A dark shape about a tile wide that the collage lost (a flipper, a branch)
    outweighs a meadow of other speckles of the same mean: with the structure term the
    lost shape's tiles are the ones refined; the thesis's term alone prefers the
    speckles (the shape is less salient than speckles and its outline is an edge)."""
    rng = np.random.default_rng(5)
    labels = _labels()
    target = np.full((16, 64, 3), 0.5, np.float32)
    collage = target.copy()
    # tiles 0-3: the target's speckles, the collage's other speckles (same mean)
    target[:, :32, 0] += rng.choice([-0.1, 0.1], (16, 32))
    collage[:, :32, 0] += rng.choice([-0.1, 0.1], (16, 32))
    # tiles 5 and 6: a dark shape of the target over most of both, missing from the collage
    target[2:14, 41:55, 0] = 0.2
    salience = np.ones((16, 64), np.float32)
    salience[:, 32:] = 0.4  # a flat shape is less salient than speckles (corner map)
    edge = np.ones((16, 64), np.float32)
    edge[1:15, 40:56] = 0.3  # and its outline is a strong step edge: F is low
    plain = error_density(error_map(collage, target, salience, edge), labels, 8)
    assert set(select_active(plain, 0.25)) <= {0, 1, 2, 3}
    sigma = 2.0
    seen = error_density(error_map(collage, target, salience, edge, structure_sigma=sigma),
                         labels, 8)
    np.testing.assert_array_equal(select_active(seen, 0.25), [5, 6])
    with pytest.raises(ValueError, match="structure_sigma"):
        error_map(collage, target, salience, edge, structure_sigma=-1.0)


def test_structure_sigma_is_a_share_of_the_mean_tile_radius() -> None:
    from worker.engine.refine import STRUCTURE_SHARE, structure_sigma

    radius = np.sqrt(1024 * 768 / (np.pi * 100))
    assert structure_sigma((768, 1024), 100) == pytest.approx(STRUCTURE_SHARE * radius)
    assert structure_sigma((768, 1024), 400) == pytest.approx(structure_sigma((768, 1024), 100) / 2)
    with pytest.raises(ValueError, match="n_tiles"):
        structure_sigma((10, 10), 0)
