"""Properties of the collage quality measures (worker.engine.metrics)."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from skimage import data
from skimage.color import deltaE_ciede2000, rgb2lab
from skimage.metrics import structural_similarity

from worker.engine.color import luminance
from worker.engine.metrics import (
    _blur_samples,
    _low_pass,
    accuracy_at_distance,
    collage_metrics,
    detail_correlation,
    detail_retention,
    tile_statistics,
    viewing_blur,
)


@pytest.fixture(scope="module")
def photo() -> np.ndarray:
    image = data.chelsea().astype(np.float32) / 255.0
    return cv2.resize(image, (200, 150), interpolation=cv2.INTER_AREA)


def noise(seed: int, shape: tuple[int, int] = (128, 128)) -> np.ndarray:
    return np.random.default_rng(seed).random((*shape, 3)).astype(np.float32)


def quadrant_labels(size: int = 128) -> np.ndarray:
    labels = np.zeros((size, size), np.int64)
    half = size // 2
    labels[:half, half:] = 1
    labels[half:, :half] = 2
    labels[half:, half:] = 3
    return labels


def strict_json(value: object) -> str:
    return json.dumps(value, allow_nan=False)


# --- viewing_blur ----------------------------------------------------------------------


def test_viewing_blur_sigma_is_a_fraction_of_the_diagonal(photo) -> None:
    sigma = 0.02 * np.hypot(150, 200)  # = 5.0
    expected = cv2.GaussianBlur(photo, (0, 0), sigma, borderType=cv2.BORDER_REFLECT)
    np.testing.assert_allclose(viewing_blur(photo, 0.02), expected, atol=1e-6)
    gray = luminance(photo)
    assert viewing_blur(gray, 0.02).shape == gray.shape
    unchanged = viewing_blur(photo, 0.0)
    assert np.array_equal(unchanged, photo)
    assert unchanged is not photo


@pytest.mark.parametrize("fraction", [-0.01, float("nan"), float("inf")])
def test_viewing_blur_rejects_bad_fractions(photo, fraction) -> None:
    with pytest.raises(ValueError, match="fraction"):
        viewing_blur(photo, fraction)


# --- accuracy_at_distance --------------------------------------------------------------


def test_identical_images_score_perfectly(photo) -> None:
    scores = accuracy_at_distance(photo, photo.copy())
    assert set(scores) == {"psnr_y", "ssim_y", "ciede2000_2pct"}
    assert set(scores["psnr_y"]) == {"0.01", "0.02", "0.04"}
    assert all(value >= 99.0 for value in scores["psnr_y"].values())
    assert all(value == pytest.approx(1.0) for value in scores["ssim_y"].values())
    assert scores["ciede2000_2pct"] == pytest.approx(0.0, abs=1e-6)


def test_a_blurred_copy_looks_better_from_further_away(photo) -> None:
    blurred = cv2.GaussianBlur(photo, (0, 0), 3.0)
    scores = accuracy_at_distance(blurred, photo)
    assert scores["psnr_y"]["0.01"] < scores["psnr_y"]["0.02"] < scores["psnr_y"]["0.04"]
    assert scores["ssim_y"]["0.01"] < scores["ssim_y"]["0.04"]
    assert scores["ciede2000_2pct"] > 0.0


def test_accuracy_is_plain_json_and_takes_custom_fractions(photo) -> None:
    scores = accuracy_at_distance(noise(0, (150, 200)), photo, fractions=(0.005, 0.03))
    assert set(scores["psnr_y"]) == {"0.005", "0.03"}
    assert all(type(value) is float for value in scores["psnr_y"].values())
    assert type(scores["ciede2000_2pct"]) is float
    strict_json(scores)


def test_accuracy_does_not_mutate_and_validates(photo) -> None:
    copy = photo.copy()
    accuracy_at_distance(photo, photo)
    assert np.array_equal(photo, copy)
    with pytest.raises(ValueError, match="same shape"):
        accuracy_at_distance(photo, photo[1:])
    with pytest.raises(ValueError, match="target"):
        accuracy_at_distance(photo, luminance(photo))
    with pytest.raises(ValueError, match="fraction"):
        accuracy_at_distance(photo, photo, fractions=(0.01, -1.0))
    with pytest.raises(ValueError, match="fractions"):
        accuracy_at_distance(photo, photo, fractions=())


# --- fast path of the accuracy measures (blurred samples every f pixels) -----------------


@pytest.fixture(scope="module")
def astronaut() -> np.ndarray:
    image = data.astronaut().astype(np.float32) / 255.0
    return cv2.resize(image, (512, 384), interpolation=cv2.INTER_AREA)


def reference_accuracy(collage, target, fractions) -> dict:
    """accuracy_at_distance computed at full resolution (viewing_blur + skimage)."""
    psnr, ssim = {}, {}
    for fraction in fractions:
        blurred_c = viewing_blur(luminance(collage), fraction)
        blurred_t = viewing_blur(luminance(target), fraction)
        mse = np.mean((blurred_c.astype(np.float64) - blurred_t) ** 2)
        psnr[f"{fraction:g}"] = 10.0 * np.log10(1.0 / max(mse, 1e-10))
        ssim[f"{fraction:g}"] = structural_similarity(blurred_c, blurred_t, data_range=1.0)
    lab_c = rgb2lab(np.clip(viewing_blur(collage, 0.02), 0.0, 1.0))
    lab_t = rgb2lab(np.clip(viewing_blur(target, 0.02), 0.0, 1.0))
    ciede = float(np.mean(deltaE_ciede2000(lab_c, lab_t)))
    return {"psnr_y": psnr, "ssim_y": ssim, "ciede2000_2pct": ciede}


def perturbed(image: np.ndarray, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    shifted = np.roll(0.9 * image + 0.04, (5, -3), axis=(0, 1))
    return np.clip(shifted + rng.normal(0.0, 0.05, image.shape), 0.0, 1.0).astype(np.float32)


@pytest.mark.parametrize("fraction", [0.02, 0.04, 0.1])
def test_blur_samples_are_the_full_resolution_blur_at_the_block_centres(astronaut, fraction):
    image = astronaut[:301, :457]  # odd sizes: the last blocks stick out of the image
    samples = _blur_samples(image, fraction)
    step = samples.step
    assert step >= 3 and step % 2 == 1
    reference = viewing_blur(image, fraction)
    centres_r = np.arange(samples.inside.shape[0]) * step + (step - 1) // 2
    centres_c = np.arange(samples.inside.shape[1]) * step + (step - 1) // 2
    keep_r, keep_c = centres_r < image.shape[0], centres_c < image.shape[1]
    got = samples.inside[keep_r][:, keep_c]
    expected = reference[centres_r[keep_r]][:, centres_c[keep_c]]
    np.testing.assert_allclose(got, expected, atol=2e-4)  # borders included


def test_fast_accuracy_matches_the_full_resolution_reference(astronaut):
    fractions = (0.02, 0.04, 0.08)  # sigma 12.8, 25.6 and 51 px: steps 3, 7 and 17
    collage = perturbed(astronaut)
    fast = accuracy_at_distance(collage, astronaut, fractions=fractions)
    reference = reference_accuracy(collage, astronaut, fractions)
    for key in fast["psnr_y"]:
        assert fast["psnr_y"][key] == pytest.approx(reference["psnr_y"][key], abs=0.02)
        assert fast["ssim_y"][key] == pytest.approx(reference["ssim_y"][key], abs=2e-4)
    assert fast["ciede2000_2pct"] == pytest.approx(reference["ciede2000_2pct"], abs=0.01)


def test_fast_psnr_holds_for_a_difference_of_pure_detail(astronaut):
    # A blurred copy differs only by high frequencies, which the decimation could alias
    # onto the little that survives the viewing blur: the hardest case (here 60-70 dB).
    blurred = cv2.GaussianBlur(astronaut, (0, 0), 2.0)
    fractions = (0.02, 0.04)
    fast = accuracy_at_distance(blurred, astronaut, fractions=fractions)
    reference = reference_accuracy(blurred, astronaut, fractions)
    for key in fast["psnr_y"]:
        assert fast["psnr_y"][key] == pytest.approx(reference["psnr_y"][key], abs=0.1)


def test_small_blurs_stay_at_full_resolution(photo):
    # sigma = 0.01 * 250 = 2.5 px (and 5 px): below the fast path's 9 px, so computed as
    # before, up to float32 rounding (the 2% luminance is taken from the blurred colours).
    fractions = (0.01, 0.02)
    collage = perturbed(photo, seed=1)
    scores = accuracy_at_distance(collage, photo, fractions=fractions)
    reference = reference_accuracy(collage, photo, fractions)
    for key in scores["psnr_y"]:
        assert scores["psnr_y"][key] == pytest.approx(reference["psnr_y"][key], abs=1e-5)
        assert scores["ssim_y"][key] == pytest.approx(reference["ssim_y"][key], abs=1e-6)
    assert scores["ciede2000_2pct"] == pytest.approx(reference["ciede2000_2pct"], abs=1e-9)
    assert _blur_samples(photo, 0.02).step == 1


# --- tile_statistics -------------------------------------------------------------------


def test_tile_statistics_on_a_hand_made_map() -> None:
    # 4 x 6 pixels: tile 0 the left 2 x 2 block, 1 a 2 x 4 block, 2 a 2 x 3 block, 3 the rest.
    labels = np.array(
        [
            [0, 0, 1, 1, 1, 1],
            [0, 0, 1, 1, 1, 1],
            [2, 2, 2, 3, 3, 3],
            [2, 2, 2, 3, 3, 3],
        ]
    )
    stats = tile_statistics(labels, np.array([7, 3, 7, 9]))
    assert stats["tile_count"] == 4
    assert stats["empty_tiles"] == 0
    areas = stats["area_px"]
    assert (areas["min"], areas["max"]) == (4, 8)
    assert areas["median"] == 6.0
    assert areas["mean"] == 6.0
    assert areas["p10"] == pytest.approx(np.percentile([4, 8, 6, 6], 10))
    assert areas["p90"] == pytest.approx(np.percentile([4, 8, 6, 6], 90))
    assert stats["median_area_cells"] == pytest.approx(6.0 / 1024.0)
    assert stats["distinct_photos"] == 3
    assert stats["repeats"] == 2  # tiles 0 and 2 share photo 7
    # Centroids (row, col): tile 0 (0.5, 0.5), tile 2 (2.5, 1.0).
    assert stats["nearest_repeat_px"] == pytest.approx(np.hypot(2.0, 0.5))
    strict_json(stats)


def test_tile_statistics_nearest_repeat_is_the_closest_pair() -> None:
    labels = np.repeat(np.arange(5)[None, :], 3, axis=0).repeat(10, axis=1)  # 3 x 50 strips
    stats = tile_statistics(labels, np.array([1, 2, 1, 1, 2]))
    assert stats["repeats"] == 5
    assert stats["distinct_photos"] == 2
    # Photo 1 at strips 0, 2, 3 (closest: 2 and 3, 10 px), photo 2 at 1 and 4 (30 px).
    assert stats["nearest_repeat_px"] == pytest.approx(10.0)


def test_tile_statistics_without_repeats_and_with_an_empty_tile() -> None:
    labels = np.array([[0, 0, 2], [0, 0, 2]])
    stats = tile_statistics(labels, np.array([4, 5, 6]))
    assert stats["repeats"] == 0
    assert stats["nearest_repeat_px"] is None
    assert stats["empty_tiles"] == 1
    assert stats["area_px"]["min"] == 0
    strict_json(stats)


def test_tile_statistics_validates() -> None:
    labels = np.array([[0, 1], [1, 2]])
    with pytest.raises(ValueError, match="labels"):
        tile_statistics(labels, np.array([1, 2]))
    with pytest.raises(ValueError, match="labels"):
        tile_statistics(labels.astype(float), np.array([1, 2, 3]))
    with pytest.raises(ValueError, match="photo_ids"):
        tile_statistics(labels, np.array([[1, 2, 3]]))


# --- detail_correlation ----------------------------------------------------------------


def test_detail_correlation_of_an_image_with_itself_is_one(photo) -> None:
    labels = quadrant_labels(150)[:, :100].repeat(2, axis=1)
    per_tile = detail_correlation(photo, photo.copy(), labels)
    assert per_tile.shape == (4,)
    np.testing.assert_allclose(per_tile, 1.0, atol=1e-9)


def test_detail_correlation_of_independent_noise_is_about_zero() -> None:
    per_tile = detail_correlation(noise(1), noise(2), quadrant_labels())
    assert np.abs(per_tile).max() < 0.1


def test_detail_correlation_of_an_inverted_image_is_minus_one(photo) -> None:
    labels = quadrant_labels(150)[:, :100].repeat(2, axis=1)
    np.testing.assert_allclose(detail_correlation(1.0 - photo, photo, labels), -1.0, atol=1e-6)


def test_detail_correlation_matches_a_per_tile_reference() -> None:
    first, second = noise(3), noise(4)
    mixed = np.clip(0.6 * first + 0.4 * second, 0.0, 1.0)
    labels = quadrant_labels()
    per_tile = detail_correlation(mixed, first, labels, sigma=1.5)

    def detail(image: np.ndarray) -> np.ndarray:
        y = luminance(image).astype(np.float64)
        low = cv2.GaussianBlur(luminance(image), (0, 0), 1.5, borderType=cv2.BORDER_REFLECT)
        return y - low

    for k in range(4):
        inside = labels == k
        expected = np.corrcoef(detail(mixed)[inside], detail(first)[inside])[0, 1]
        assert per_tile[k] == pytest.approx(expected, abs=1e-5)


def test_detail_correlation_of_flat_tiles_is_nan_safe() -> None:
    flat = np.full((64, 64, 3), 0.3, np.float32)
    labels = quadrant_labels(64)
    assert np.array_equal(detail_correlation(flat, flat + 0.2, labels), np.ones(4))
    assert np.array_equal(detail_correlation(flat, noise(5, (64, 64)), labels), np.zeros(4))
    with_empty = labels.copy()
    with_empty[with_empty == 2] = 4  # label 2 now has no pixel
    per_tile = detail_correlation(flat, flat, with_empty)
    assert per_tile.shape == (5,)
    assert np.isnan(per_tile[2])
    assert np.all(per_tile[[0, 1, 3, 4]] == 1.0)


def test_detail_correlation_validates(photo) -> None:
    labels = np.zeros(photo.shape[:2], np.int64)
    with pytest.raises(ValueError, match="labels"):
        detail_correlation(photo, photo, labels[1:])
    with pytest.raises(ValueError, match="sigma"):
        detail_correlation(photo, photo, labels, sigma=0.0)
    with pytest.raises(ValueError, match="labels"):
        detail_correlation(photo, photo, labels - 1)


# --- detail_retention ------------------------------------------------------------------


def test_detail_retention_is_the_share_of_the_photos_detail_amplitude_kept(photo) -> None:
    """A smear keeps the detail's pattern (correlation 1) but not its amplitude: the
    retention says how much; a shift of colour keeps it all; a replaced tile none."""
    labels = quadrant_labels(150)[:, :100].repeat(2, axis=1)
    base = cv2.GaussianBlur(photo, (0, 0), 12.0)
    smeared = base + 0.3 * (photo - base)  # the tile's detail washed out to 30%
    assert np.all(detail_correlation(smeared, photo, labels, sigma=3.0) > 0.99)
    np.testing.assert_allclose(detail_retention(smeared, photo, labels, sigma=3.0), 0.3,
                               atol=0.02)
    shifted = photo + np.array([0.1, -0.05, 0.02], np.float32)  # colours bent, detail kept
    np.testing.assert_allclose(detail_retention(shifted, photo, labels), 1.0, atol=1e-3)
    replaced = detail_retention(noise(3, photo.shape[:2]), photo, labels)
    assert np.all(replaced < 0.1)
    flat = np.full_like(photo, 0.4)
    assert np.array_equal(detail_retention(photo, flat, labels), np.ones(4))
    with pytest.raises(ValueError, match="sigma"):
        detail_retention(photo, photo, labels, sigma=-1.0)


# --- collage_metrics -------------------------------------------------------------------


def test_collage_metrics_bundle_is_strict_json(photo) -> None:
    labels = quadrant_labels(150)[:, :100].repeat(2, axis=1)
    photo_ids = np.array([0, 1, 0, 2])
    result = np.clip(photo + 0.05, 0.0, 1.0)
    target = cv2.GaussianBlur(photo, (0, 0), 4.0)

    plain = collage_metrics(result, target, labels, photo_ids)
    assert set(plain) == {"accuracy", "tiles"}
    assert plain["tiles"]["repeats"] == 2

    full = collage_metrics(result, target, labels, photo_ids, uncorrected=photo)
    assert set(full) == {"accuracy", "tiles", "accuracy_uncorrected", "detail_correlation",
                         "detail_retention"}
    assert full["detail_correlation"]["median"] == pytest.approx(1.0, abs=1e-3)
    assert full["detail_retention"]["area_mean"] == pytest.approx(1.0, abs=1e-3)
    assert full["detail_retention"]["area_share_half_kept"] == 1.0
    assert full["accuracy_uncorrected"] == accuracy_at_distance(photo, target)
    text = strict_json(full)
    assert json.loads(text) == full


# --- discernibility shares ------------------------------------------------------------


def test_discernibility_shares_are_of_area_and_add_up_over_levels() -> None:
    from worker.engine.metrics import discernibility_shares

    labels = np.zeros((10, 10), np.int64)
    labels[:, 5:] = 1          # tile 1: 50 px
    labels[:2, :2] = 2         # tile 2: 4 px (cut out of tile 0: 46 px)
    labels[8:, 8:] = 3         # tile 3: 4 px (cut out of tile 1: 46 px)
    recognised = np.array([True, False, True, False])
    levels = np.array([0, 0, 1, 1])
    shares = discernibility_shares(recognised, labels, levels)
    assert shares["area_share"] == pytest.approx(50 / 100)
    assert shares["tile_share"] == 0.5
    assert (shares["tiles"], shares["recognised_tiles"]) == (4, 2)
    level0, level1 = shares["levels"]["0"], shares["levels"]["1"]
    assert level0["area_share"] == pytest.approx(46 / 92)
    assert level1["area_share"] == pytest.approx(4 / 8)
    assert level0["collage_share"] + level1["collage_share"] == pytest.approx(1.0)
    total = sum(v["area_share"] * v["collage_share"] for v in shares["levels"].values())
    assert total == pytest.approx(shares["area_share"])
    with pytest.raises(ValueError, match="recognised and levels"):
        discernibility_shares(recognised[:3], labels, levels[:3])


@pytest.mark.parametrize("sigma", [24.0, 40.0, 64.0])
def test_the_reduced_low_pass_of_a_large_sigma_is_the_full_gaussian(sigma: float) -> None:
    # a photo's luminance at 1536 x 1024 plus fine noise: the area averaging must not
    # alias the noise and the blur must have the full sigma (not sigma / f, not sigma)
    image = cv2.resize(data.astronaut(), (1536, 1024)).astype(np.float32) / 255.0
    y = luminance(image) + 0.2 * np.random.default_rng(3).random((1024, 1536), np.float32)
    full = cv2.GaussianBlur(y, (0, 0), sigmaX=sigma, sigmaY=sigma,
                            borderType=cv2.BORDER_REFLECT)
    reduced = _low_pass(y, sigma)
    assert reduced.shape == y.shape and reduced.dtype == np.float32
    assert np.abs(reduced - full).max() < 2e-3
    assert np.abs(reduced - full).mean() < 2e-4


def test_the_detail_band_of_a_small_collage_is_blurred_at_full_resolution() -> None:
    y = noise(5, (96, 128))[..., 0]
    full = cv2.GaussianBlur(y, (0, 0), sigmaX=16.0, sigmaY=16.0, borderType=cv2.BORDER_REFLECT)
    np.testing.assert_array_equal(_low_pass(y, 16.0), full)
