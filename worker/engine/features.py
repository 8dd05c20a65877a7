"""Feature maps of chapter 3 of the thesis (ALGORITHM.md section 1).

Every function takes a 2-D float32 image (one channel, usually luminance Y in
[0, 1]), never mutates it, and returns a new float32 array of the same shape.

``M(., r)`` is the median filter of radius ``r`` (a ``(2r+1) x (2r+1)`` square
window, replicated borders). OpenCV's ``medianBlur`` is used on a uint8
quantisation of the input spread over the full 0..255 range: the median
commutes with that monotone map, so the only error is the quantisation step
``(max - min) / 255`` (tested against scipy's float median). For radii 3-12 on
1-4 MP images it is one to two orders of magnitude faster than a float median.

``G_r`` is a normalised Gaussian blur of radius ``r``; we take ``sigma = r / 2``.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

from worker.engine._checks import check_image_2d, check_non_negative, check_unit

__all__ = [
    "corner_map",
    "edge_maps",
    "gaussian_blur",
    "gradient_magnitude",
    "median_filter",
    "salience_map",
    "texture_contrast",
    "texture_contrast_multiscale",
]


def median_filter(image: np.ndarray, radius: int) -> np.ndarray:
    """Median filter ``M(image, radius)`` over a ``(2r+1)^2`` square window.

    Parameters
    ----------
    image : (M, N) ndarray
        Float image, any range.
    radius : int
        Window radius in pixels; 0 returns a copy.

    Returns
    -------
    (M, N) float32 ndarray
    """
    image = check_image_2d(image, "image", np.float32)
    check_non_negative(radius, "radius")
    radius = int(radius)
    if radius == 0:
        return image.copy()
    lo = float(image.min())
    hi = float(image.max())
    if hi <= lo:
        return image.copy()
    ksize = 2 * radius + 1
    if ksize <= 5:
        # OpenCV filters float32 exactly for 3x3 and 5x5.
        return cv2.medianBlur(np.ascontiguousarray(image), ksize)
    scale = 255.0 / (hi - lo)
    quantised = np.rint((image - lo) * scale).astype(np.uint8)
    filtered = cv2.medianBlur(quantised, ksize)
    return filtered.astype(np.float32) * np.float32(1.0 / scale) + np.float32(lo)


def gaussian_blur(image: np.ndarray, radius: float) -> np.ndarray:
    """Normalised Gaussian blur ``G_r * image`` with ``sigma = radius / 2``."""
    image = check_image_2d(image, "image", np.float32)
    check_non_negative(radius, "radius")
    if radius == 0:
        return image.copy()
    sigma = radius / 2.0
    return cv2.GaussianBlur(image, (0, 0), sigmaX=sigma, sigmaY=sigma,
                            borderType=cv2.BORDER_REFLECT)


def texture_contrast(image: np.ndarray, radius: int, *, iterations: int = 1) -> np.ndarray:
    """Texture contrast ``tau_r`` (eq 3.1), optionally iterated (``tau_n`` of eq 3.5).

    One iteration is ``M(|I - M(I, r)|, r)``: uniform over a stationary texture,
    proportional to its contrast, and ~0 along clean step edges (the median
    keeps steps, so ``|I - M(I)|`` vanishes there). With ``iterations = n`` the
    histogram of ``I`` is folded ``n`` times about its local median (eq 3.4)
    before the final median, which lowers the magnitude of the term.
    """
    image = check_image_2d(image, "image", np.float32)
    check_non_negative(radius, "radius")
    if iterations < 1:
        msg = f"iterations must be >= 1, got {iterations}"
        raise ValueError(msg)
    folded = image
    for _ in range(iterations):
        folded = np.abs(folded - median_filter(folded, radius))
    return median_filter(folded, radius)


def texture_contrast_multiscale(image: np.ndarray, radius: int, *, terms: int = 3) -> np.ndarray:
    """Spatially precise texture contrast ``tau_final`` (eq 3.5).

    ``tau_final(I, r) = sum_n tau_n(I, r / 2^n)``: term ``n`` (counted from 0)
    folds the image ``n + 1`` times at radius ``r / 2^n`` (at least 1). Finer
    terms are smaller but sharper, so corners of textured regions fill in.
    """
    image = check_image_2d(image, "image", np.float32)
    if radius < 1:
        msg = f"radius must be >= 1, got {radius}"
        raise ValueError(msg)
    if terms < 1:
        msg = f"terms must be >= 1, got {terms}"
        raise ValueError(msg)
    total = np.zeros_like(image)
    for n in range(terms):
        term_radius = max(1, round(radius / 2**n))
        total += texture_contrast(image, term_radius, iterations=n + 1)
    return total


def corner_map(
    image: np.ndarray,
    radius: int,
    *,
    max_iterations: int = 8,
    tolerance: float = 1.0 / 255.0,
) -> np.ndarray:
    """Corner map ``Corner(I, r) = lim I_n`` with ``I_n = |I_{n-1} - M(I_{n-1}, r)|`` (eq 3.4, 3.6).

    Each iteration folds the local histogram about its median. The local median
    goes to 0 after a few iterations, after which folding changes nothing; what
    is left is non-zero only at corners and fine details, ~0 on flat regions,
    along straight step edges and over stationary textures.

    Iteration stops once the local median is below ``tolerance`` (relative to
    the input's range) on 99% of the pixels, or after ``max_iterations``.
    """
    image = check_image_2d(image, "image", np.float32)
    check_non_negative(radius, "radius")
    if max_iterations < 1:
        msg = f"max_iterations must be >= 1, got {max_iterations}"
        raise ValueError(msg)
    span = float(image.max() - image.min())
    if span == 0.0:
        return np.zeros_like(image)
    threshold = tolerance * span
    current = image
    for _ in range(max_iterations):
        local_median = median_filter(current, radius)
        if np.count_nonzero(local_median > threshold) <= 0.01 * current.size:
            break
        current = np.abs(current - local_median)
    return current


def gradient_magnitude(image: np.ndarray, radius: float) -> np.ndarray:
    """Scale-normalised gradient magnitude ``xi_r = |grad(G_r * I)|`` (eq 3.7).

    Normalised by ``sigma * sqrt(2 pi)`` so that an ideal step of height ``h``
    gives a peak of ``h`` at every scale; clipped to [0, 1].
    """
    image = check_image_2d(image, "image", np.float32)
    if radius <= 0:
        msg = f"radius must be > 0, got {radius}"
        raise ValueError(msg)
    blurred = gaussian_blur(image, radius)
    gx = cv2.Sobel(blurred, cv2.CV_32F, 1, 0, ksize=3, scale=0.125)
    gy = cv2.Sobel(blurred, cv2.CV_32F, 0, 1, ksize=3, scale=0.125)
    # numpy, not cv2.magnitude: OpenCV's SIMD and scalar paths round differently, so its
    # result depends on the array's memory alignment (a seed must reproduce a collage)
    magnitude = np.sqrt(gx * gx + gy * gy) * np.float32((radius / 2.0) * np.sqrt(2.0 * np.pi))
    return np.clip(magnitude, 0.0, 1.0)


def edge_maps(
    image: np.ndarray,
    radii: Sequence[float],
    *,
    spread: float | None = None,
    floor: float = 0.1,
    corner_radius_factor: float = 2.0,
) -> np.ndarray:
    """Multi-scale edge maps ``F_S`` for each scale, coarse to fine (eq 3.7-3.10).

    For each radius ``r`` (coarsest first): ``F''_r = 1 - Corner(xi_r)`` removes
    texture edges (eq 3.8; the corner map's median radius is
    ``corner_radius_factor * r`` so that an edge ridge stays thin within the
    window); ``F'_S = prod_{s<=S} F''_s`` keeps every coarser edge at finer
    scales (eq 3.9); ``F_S = G_R(F'_S) F'_S (1 - c) + c`` spreads the low
    weight around edges and floors it at ``c`` (eq 3.10).

    Parameters
    ----------
    image : (M, N) ndarray
        Luminance in [0, 1].
    radii : sequence of float
        Edge scales in pixels, coarsest first (one per refinement level).
    spread : float, optional
        Falloff radius ``R``; defaults to each level's own radius times 2.
    floor : float
        Minimum weight ``c`` in [0, 1).

    Returns
    -------
    (S, M, N) float32 ndarray
        ``F`` per scale, in ``[c, 1]``: low on strong step edges, ~1 elsewhere.
    """
    image = check_image_2d(image, "image", np.float32)
    if len(radii) == 0:
        msg = "radii must name at least one scale"
        raise ValueError(msg)
    if not 0.0 <= floor < 1.0:
        msg = f"floor must be in [0, 1), got {floor}"
        raise ValueError(msg)
    if any(r <= 0 for r in radii):
        msg = f"every radius must be > 0, got {list(radii)}"
        raise ValueError(msg)
    product = np.ones_like(image)
    out = np.empty((len(radii), *image.shape), dtype=np.float32)
    for level, radius in enumerate(radii):
        xi = gradient_magnitude(image, radius)
        corner_radius = max(1, round(corner_radius_factor * radius))
        f_second = 1.0 - np.clip(corner_map(xi, corner_radius), 0.0, 1.0)
        product = product * f_second
        falloff = spread if spread is not None else 2.0 * radius
        out[level] = gaussian_blur(product, falloff) * product * (1.0 - floor) + floor
    return out


def salience_map(
    image: np.ndarray,
    radius: int,
    *,
    floor: float = 0.2,
    smooth: float | None = None,
) -> np.ndarray:
    """Salience ``S = Corner_r(T)`` with its minimum raised to ``floor`` (eq 7.4).

    The corner map is normalised by its 99.5th percentile (so a few extreme
    pixels do not flatten the map), clipped to [0, 1], optionally smoothed
    with ``G_smooth`` (default ``radius``), and mapped to ``floor + (1 - floor) S``.
    """
    image = check_image_2d(image, "image", np.float32)
    check_unit(floor, "floor")
    corners = corner_map(image, radius)
    smooth = radius if smooth is None else smooth
    if smooth > 0:
        corners = gaussian_blur(corners, smooth)
    top = float(np.percentile(corners, 99.5))
    normalised = np.clip(corners / top, 0.0, 1.0) if top > 0 else np.zeros_like(corners)
    return (floor + (1.0 - floor) * normalised).astype(np.float32)
