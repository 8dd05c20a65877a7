"""Per-photo descriptors of the library (thesis 4.4, 7.1; ALGORITHM.md section 2).

Each photo is decoded once and reduced to what matching needs, so a collage
never re-reads the full-size photos (thesis chapters 4.4, 7.1):

- a pyramid of Y, I, Q and texture contrast ``tau`` (eq 3.1, one iteration,
  radius :data:`TAU_RADIUS`) at long sides :data:`PYRAMID_SIDES`, quantised to
  uint8 (:func:`worker.engine.store.quantise`);
- 8-bin histograms of local means of Y, I, Q, tau over windows of
  :data:`HIST_WINDOWS` of the long side (on the smallest level), the data of
  the library reduction of matching (eq 4.7: an image scores the height of
  its bin containing the tile's mean);
- a thumbnail JPEG for the UI and a preview JPEG used for compositing;
- a content map and face boxes (:mod:`worker.engine.content`): where the
  photo's recognisable subject is, for matching that keeps it (issue 14).

:func:`describe_file` and :func:`describe_image` return them as a
:class:`PhotoDescriptor`; :mod:`worker.engine.index` stores them.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from worker.engine.color import IQ_BOUND, rgb_to_yiq
from worker.engine.content import content_map, detect_faces
from worker.engine.features import texture_contrast
from worker.engine.io import DEFAULT_MAX_PIXELS, decode_image, encode_jpeg, to_uint8
from worker.engine.recognition import PhotoFeatures, features_of_jpeg
from worker.engine.store import TAU_GAIN, quantise

__all__ = [
    "HIST_BINS",
    "HIST_RANGES",
    "HIST_WINDOWS",
    "PREVIEW_SIDE",
    "PYRAMID_SIDES",
    "TAU_RADIUS",
    "THUMB_SIDE",
    "PhotoDescriptor",
    "describe_file",
    "describe_image",
    "feature_channels",
    "local_mean_histograms",
    "pyramid",
    "resize_long_side",
    "scaled_shape",
]

#: Long sides of the stored pyramid levels (largest first); aspect ratio kept.
PYRAMID_SIDES: tuple[int, ...] = (256, 128, 64)
#: Window sides of the local-mean histograms, as fractions of the long side.
HIST_WINDOWS: tuple[float, ...] = (0.75, 0.5, 0.33, 0.25)
HIST_BINS = 8
#: Fixed histogram ranges of Y, I, Q, tau.
HIST_RANGES: tuple[tuple[float, float], ...] = (
    (0.0, 1.0),
    (-IQ_BOUND, IQ_BOUND),
    (-IQ_BOUND, IQ_BOUND),
    (0.0, 1.0 / TAU_GAIN),
)
#: Median radius of the texture contrast at every pyramid level.
TAU_RADIUS = 2
THUMB_SIDE, THUMB_QUALITY = 256, 85
PREVIEW_SIDE, PREVIEW_QUALITY = 768, 90
# Decode JPEGs just large enough for the largest thing made from them.
_DECODE_SIDE = max(PREVIEW_SIDE, THUMB_SIDE, *PYRAMID_SIDES)

_HIST_LO = np.array([lo for lo, _ in HIST_RANGES], dtype=np.float32)
_HIST_SCALE = np.array([HIST_BINS / (hi - lo) for lo, hi in HIST_RANGES], dtype=np.float32)


@dataclass(frozen=True, slots=True, eq=False)
class PhotoDescriptor:
    """Everything stored about one photo.

    Attributes
    ----------
    pyramid : tuple of (h, w, 4) uint8 ndarray
        Quantised Y, I, Q, tau at each of :data:`PYRAMID_SIDES`.
    hist : (W, 4, 8) float32 ndarray
        Local-mean histograms, each summing to 1.
    thumbnail, preview : bytes
        JPEG files.
    height, width : int
        Upright size of the original.
    content : (h, w) uint8 ndarray
        The content map (:func:`worker.engine.content.content_map`).
    faces : (K, 4) float32 ndarray
        Face boxes (r0, c0, r1, c1) in fractions of the photo's height and width.
    sift : PhotoFeatures
        SIFT features of the preview JPEG (:func:`worker.engine.recognition.features_of_jpeg`:
        what a store upgrade computes from the stored preview too).
    """

    pyramid: tuple[np.ndarray, ...]
    hist: np.ndarray
    thumbnail: bytes
    preview: bytes
    height: int
    width: int
    content: np.ndarray
    faces: np.ndarray
    sift: PhotoFeatures


def scaled_shape(height: int, width: int, long_side: int) -> tuple[int, int]:
    """``(rows, cols)`` of an image scaled so its long side is ``long_side``, aspect kept."""
    if height < 1 or width < 1 or long_side < 1:
        msg = f"sizes must be >= 1, got {height}x{width} -> {long_side}"
        raise ValueError(msg)
    scale = long_side / max(height, width)
    if height >= width:
        return long_side, max(1, round(width * scale))
    return max(1, round(height * scale)), long_side


def resize_long_side(image: np.ndarray, long_side: int, *, enlarge: bool = True) -> np.ndarray:
    """Resize ``(M, N[, C])`` so its long side is ``long_side`` (the input if it already is).

    Shrinks by 2x or more with area averaging (``INTER_AREA``, the pyramid's
    2x steps), by less than 2x bilinearly (``INTER_LINEAR``: for factors below
    2 it is as close to a one-step area reduction from the original as a
    second area pass, and 5x faster than OpenCV's fractional area path); enlarges
    bicubically (``INTER_CUBIC``, clipped to [0, 1] for float input) unless
    ``enlarge`` is False, in which case a smaller image is returned as is.
    """
    height, width = image.shape[:2]
    shape = scaled_shape(height, width, long_side)
    if shape == (height, width) or (not enlarge and long_side >= max(height, width)):
        return image
    factor = max(height, width) / long_side
    if factor >= 2:
        return cv2.resize(image, shape[::-1], interpolation=cv2.INTER_AREA)
    if factor > 1:
        return cv2.resize(image, shape[::-1], interpolation=cv2.INTER_LINEAR)
    enlarged = cv2.resize(image, shape[::-1], interpolation=cv2.INTER_CUBIC)
    if np.issubdtype(enlarged.dtype, np.floating):
        np.clip(enlarged, 0.0, 1.0, out=enlarged)
    return enlarged


def feature_channels(rgb: np.ndarray, *, radius: int = TAU_RADIUS) -> np.ndarray:
    """``(M, N, 3)`` RGB in [0, 1] -> ``(M, N, 4)`` float32 Y, I, Q, tau_r(Y) (eq 3.1)."""
    yiq = rgb_to_yiq(rgb)
    tau = texture_contrast(yiq[:, :, 0], radius)
    return np.concatenate([yiq, tau[:, :, None]], axis=2)


def pyramid(rgb: np.ndarray, sides: Sequence[int] = PYRAMID_SIDES) -> list[np.ndarray]:
    """Float32 ``(h, w, 4)`` feature levels of RGB (float [0, 1] or uint8) at each long side.

    Levels are ordered like ``sides`` (largest first). The first level is
    resized from ``rgb``, each next from the level above (area averaging; an
    original smaller than the first side is enlarged bicubically, so every
    photo has every level).
    """
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.size == 0:
        msg = f"expected a non-empty (M, N, 3) RGB image, got shape {rgb.shape}"
        raise ValueError(msg)
    if list(sides) != sorted(sides, reverse=True) or not sides:
        msg = f"pyramid sides must be decreasing, got {list(sides)}"
        raise ValueError(msg)
    levels = []
    if rgb.dtype == np.uint8:
        level_rgb = rgb.astype(np.float32) * np.float32(1.0 / 255.0)
    else:
        level_rgb = np.ascontiguousarray(rgb, dtype=np.float32)
    for side in sides:
        level_rgb = resize_long_side(level_rgb, side)
        levels.append(feature_channels(level_rgb))
    return levels


def local_mean_histograms(
    features: np.ndarray,
    windows: Sequence[float] = HIST_WINDOWS,
    *,
    bins: int = HIST_BINS,
) -> np.ndarray:
    """Histograms of local means of each channel, one per window size (thesis eq 4.7).

    For each fraction ``f`` of ``windows`` the channels are box-filtered with
    a square window of side ``round(f * long side)`` (clamped to the image's
    sides) and the means at every window position lying fully inside the
    image are binned into ``bins`` bins over the fixed :data:`HIST_RANGES`
    (out-of-range means go to the end bins).

    Parameters
    ----------
    features : (h, w, 4) float ndarray
        Y, I, Q, tau.

    Returns
    -------
    (len(windows), 4, bins) float32 ndarray
        Each histogram sums to 1.
    """
    if features.ndim != 3 or features.shape[2] != len(HIST_RANGES) or features.size == 0:
        msg = f"expected non-empty (h, w, 4) Y, I, Q, tau features, got shape {features.shape}"
        raise ValueError(msg)
    if not all(0 < w <= 1 for w in windows):
        msg = f"window fractions must be in (0, 1], got {list(windows)}"
        raise ValueError(msg)
    features = np.ascontiguousarray(features, dtype=np.float32)
    height, width = features.shape[:2]
    long_side = max(height, width)
    channel_offset = np.arange(len(HIST_RANGES)) * bins
    scale = _HIST_SCALE * np.float32(bins / HIST_BINS)
    out = np.empty((len(windows), len(HIST_RANGES), bins), dtype=np.float32)
    for k, fraction in enumerate(windows):
        side = max(1, round(fraction * long_side))
        kh, kw = min(side, height), min(side, width)
        means = cv2.blur(features, (kw, kh), borderType=cv2.BORDER_REPLICATE)
        # cv2.blur anchors the window at its centre (k // 2): keep fully-inside positions.
        inside = means[kh // 2:height - kh + kh // 2 + 1, kw // 2:width - kw + kw // 2 + 1]
        index = np.clip(((inside - _HIST_LO) * scale).astype(np.int64), 0, bins - 1)
        counts = np.bincount((index + channel_offset).ravel(), minlength=len(HIST_RANGES) * bins)
        counts = counts.reshape(len(HIST_RANGES), bins).astype(np.float32)
        out[k] = counts / counts.sum(axis=1, keepdims=True)
    return out


def describe_image(rgb: np.ndarray, *, height: int | None = None,
                   width: int | None = None) -> PhotoDescriptor:
    """Descriptors of a decoded ``(M, N, 3)`` RGB photo (float in [0, 1], or uint8).

    The preview is the photo shrunk to :data:`PREVIEW_SIDE` (never enlarged),
    the first pyramid level and the thumbnail the preview resized to
    :data:`PYRAMID_SIDES` ``[0]``, each next level the one above shrunk.

    ``height`` and ``width`` are the original's upright size when ``rgb`` was
    decoded smaller (JPEG draft); they default to ``rgb``'s own.
    """
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.size == 0:
        msg = f"expected a non-empty (M, N, 3) RGB image, got shape {rgb.shape}"
        raise ValueError(msg)
    # Work in 8 bits up to the first pyramid level: the JPEGs are 8-bit, and so
    # are the quantised features.
    rgb8 = to_uint8(np.ascontiguousarray(rgb))
    # The preview is never enlarged; the pyramid and thumbnail are made from it.
    preview = resize_long_side(rgb8, PREVIEW_SIDE, enlarge=False)
    top = resize_long_side(preview, PYRAMID_SIDES[0])
    levels = pyramid(top)
    thumb = top if PYRAMID_SIDES[0] == THUMB_SIDE else resize_long_side(preview, THUMB_SIDE)
    faces = detect_faces(preview)
    preview_jpeg = encode_jpeg(preview, PREVIEW_QUALITY)
    sift = features_of_jpeg(preview_jpeg)
    return PhotoDescriptor(
        pyramid=tuple(quantise(level) for level in levels),
        hist=local_mean_histograms(levels[-1]),
        thumbnail=encode_jpeg(thumb, THUMB_QUALITY),
        preview=preview_jpeg,
        height=int(rgb.shape[0] if height is None else height),
        width=int(rgb.shape[1] if width is None else width),
        content=content_map(preview, faces, keypoints=sift.points),
        faces=faces,
        sift=sift,
    )


def describe_file(source: Path | bytes, *, max_pixels: int = DEFAULT_MAX_PIXELS) -> PhotoDescriptor:
    """Decode a photo (JPEGs at reduced DCT scale when large) and describe it.

    Raises :class:`~worker.engine.io.ImageDecodeError` for files that are not usable photos.
    """
    decoded = decode_image(source, max_pixels=max_pixels, min_long_side=_DECODE_SIDE,
                           as_uint8=True)
    return describe_image(decoded.pixels, height=decoded.height, width=decoded.width)
