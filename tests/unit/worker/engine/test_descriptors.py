"""Tests of worker.engine.descriptors: per-photo pyramids, histograms and JPEGs."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from tests.conftest import save_image, synthetic_photo
from worker.engine.color import IQ_BOUND
from worker.engine.descriptors import (
    HIST_RANGES,
    HIST_WINDOWS,
    PREVIEW_SIDE,
    PYRAMID_SIDES,
    describe_file,
    describe_image,
    feature_channels,
    local_mean_histograms,
    pyramid,
    resize_long_side,
    scaled_shape,
)
from worker.engine.features import texture_contrast
from worker.engine.io import ImageDecodeError, read_image
from worker.engine.store import TAU_GAIN


def test_scaled_shape_keeps_the_aspect_ratio() -> None:
    assert scaled_shape(3000, 4000, 256) == (192, 256)
    assert scaled_shape(4000, 3000, 256) == (256, 192)
    assert scaled_shape(10, 10, 64) == (64, 64)
    assert scaled_shape(1, 5000, 64) == (1, 64)  # never zero
    with pytest.raises(ValueError, match=">= 1"):
        scaled_shape(0, 10, 64)


def test_resize_long_side_shrinks_enlarges_and_can_refuse_to_enlarge() -> None:
    rgb = synthetic_photo(30, 40, seed=0).astype(np.float32) / 255
    assert resize_long_side(rgb, 20).shape == (15, 20, 3)
    enlarged = resize_long_side(rgb, 80)
    assert enlarged.shape == (60, 80, 3)
    assert enlarged.min() >= 0 and enlarged.max() <= 1  # bicubic overshoot clipped
    assert resize_long_side(rgb, 80, enlarge=False) is rgb
    assert resize_long_side(rgb, 40) is rgb


def test_pyramid_has_every_level_even_for_small_photos() -> None:
    for height, width in [(30, 50), (600, 400), (64, 64)]:
        rgb = synthetic_photo(height, width, seed=1)
        levels = pyramid(rgb)
        assert [max(level.shape[:2]) for level in levels] == list(PYRAMID_SIDES)
        for level in levels:
            assert level.shape[2] == 4 and level.dtype == np.float32
            ratio = level.shape[0] / level.shape[1]
            assert ratio == pytest.approx(height / width, abs=0.03)


def test_feature_channels_are_yiq_and_texture_contrast() -> None:
    rgb = synthetic_photo(40, 40, seed=2).astype(np.float32) / 255
    features = feature_channels(rgb)
    y = rgb @ np.array([0.299, 0.587, 0.114], dtype=np.float32)
    np.testing.assert_allclose(features[..., 0], y, atol=1e-5)
    np.testing.assert_allclose(features[..., 3], texture_contrast(features[..., 0], 2), atol=1e-6)
    grey = np.repeat(rgb[..., :1], 3, axis=2)
    np.testing.assert_allclose(feature_channels(grey)[..., 1:3], 0, atol=1e-5)


def _brute_force_histograms(features: np.ndarray) -> np.ndarray:
    """Every fully-inside window position, its mean, binned: the definition, with loops."""
    height, width = features.shape[:2]
    out = np.zeros((len(HIST_WINDOWS), 4, 8))
    for k, fraction in enumerate(HIST_WINDOWS):
        side = max(1, round(fraction * max(height, width)))
        kh, kw = min(side, height), min(side, width)
        for r in range(height - kh + 1):
            for c in range(width - kw + 1):
                means = features[r:r + kh, c:c + kw].reshape(-1, 4).mean(axis=0)
                for channel, (lo, hi) in enumerate(HIST_RANGES):
                    b = int(np.clip(np.floor((means[channel] - lo) / (hi - lo) * 8), 0, 7))
                    out[k, channel, b] += 1
    return out / out.sum(axis=2, keepdims=True)


@pytest.mark.parametrize("shape", [(48, 64), (64, 21), (16, 64)])
def test_local_mean_histograms_match_brute_force(shape: tuple[int, int]) -> None:
    rgb = synthetic_photo(*shape, seed=3).astype(np.float32) / 255
    features = feature_channels(rgb)
    hist = local_mean_histograms(features)
    assert hist.shape == (len(HIST_WINDOWS), 4, 8)
    assert hist.dtype == np.float32
    np.testing.assert_allclose(hist.sum(axis=2), 1.0, atol=1e-6)
    np.testing.assert_allclose(hist, _brute_force_histograms(features), atol=1e-6)


def test_local_mean_histograms_use_fixed_ranges() -> None:
    flat = np.zeros((48, 64, 4), dtype=np.float32)
    flat[..., 0] = 0.99  # top Y bin
    flat[..., 1] = -IQ_BOUND  # bottom I bin
    flat[..., 2] = 5.0  # out of range -> top Q bin
    flat[..., 3] = 0.5 / TAU_GAIN  # middle of tau's range -> bin 4
    hist = local_mean_histograms(flat)
    assert np.all(hist[:, 0, 7] == 1) and np.all(hist[:, 1, 0] == 1)
    assert np.all(hist[:, 2, 7] == 1) and np.all(hist[:, 3, 4] == 1)


def test_describe_image_sizes_and_jpegs() -> None:
    rgb = synthetic_photo(900, 1200, seed=4)
    descriptor = describe_image(rgb)
    assert [level.shape for level in descriptor.pyramid] == [(192, 256, 4), (96, 128, 4),
                                                             (48, 64, 4)]
    assert all(level.dtype == np.uint8 for level in descriptor.pyramid)
    assert (descriptor.height, descriptor.width) == (900, 1200)
    assert read_image(descriptor.thumbnail).shape == (192, 256, 3)
    assert read_image(descriptor.preview).shape == (576, PREVIEW_SIDE, 3)
    small = describe_image(synthetic_photo(60, 40, seed=5))
    assert read_image(small.preview).shape == (60, 40, 3)  # the preview is never enlarged
    assert small.pyramid[0].shape == (256, 171, 4)
    with pytest.raises(ValueError, match=r"\(M, N, 3\)"):
        describe_image(np.zeros((10, 10)))


def test_describe_file_decodes_large_jpegs_reduced_but_keeps_the_original_size(
    tmp_path: Path,
) -> None:
    big = cv2.resize(synthetic_photo(200, 300, seed=6), (2400, 1600))
    path = save_image(tmp_path / "big.jpg", big, quality=90)
    descriptor = describe_file(path)
    assert (descriptor.height, descriptor.width) == (1600, 2400)
    assert read_image(descriptor.preview).shape == (512, 768, 3)
    with pytest.raises(ImageDecodeError, match="exceeds the limit"):
        describe_file(path, max_pixels=1000)
