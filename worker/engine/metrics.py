"""Quality measures of a collage (ALGORITHM.md section 0, 7 and the note after it).

Two qualities pull against each other (thesis chapter 1, 7.2): *accuracy*, how
much the collage looks like the target from a distance, and *discernibility*,
how much of each library photo survives. Accuracy is measured on the images
blurred by a Gaussian whose sigma is a fraction of the image diagonal (the
viewing-distance model of Tran et al. cited in thesis 6.2.1): PSNR and SSIM of
luminance, and the mean CIEDE2000 colour difference. Discernibility after
post-processing is measured per tile as the correlation between the high-pass
detail of the result and that of the uncorrected collage (each tile's source
photo as placed).

Every image is an ``(M, N, 3)`` RGB float array in [0, 1] unless said
otherwise; inputs are never mutated. Every dictionary returned holds only
``str`` keys, plain ``int`` / ``float`` values, ``None`` and nested
dictionaries, so ``json.dumps`` works on it (also in strict mode: PSNR is
capped, see :func:`accuracy_at_distance`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import cv2
import numpy as np
from scipy.spatial.distance import pdist
from skimage.color import deltaE_ciede2000, rgb2lab
from skimage.metrics import structural_similarity

from worker.engine._checks import check_labels, check_non_negative, check_positive, check_rgb_pair
from worker.engine.color import luminance

__all__ = [
    "accuracy_at_distance",
    "collage_metrics",
    "detail_correlation",
    "detail_retention",
    "discernibility_shares",
    "tile_statistics",
    "viewing_blur",
]

# PSNR cap: the MSE is floored at 1e-10, so identical images score 100 dB, not inf.
_MSE_FLOOR = 1e-10
# Reference cell for relative tile areas (a classical 32 x 32 photomosaic cell).
_CELL_AREA = 32 * 32
# Variance below which a tile's high-pass detail counts as flat.
_FLAT_VARIANCE = 1e-10
# Fast path of the accuracy measures: blur sigma kept on the coarse grid, in samples.
_LOW_SIGMA = 3.0
# Sigma in px from which the detail measures' low-pass runs at reduced resolution.
_REDUCED_LOW_PASS = 24.0
# skimage's SSIM defaults (win_size 7, K1 0.01, K2 0.03, data_range 1, sample covariance):
# second and fourth moments of the window offsets -3..3 per axis, covariance normalisation,
# stabilising constants and the border left out of the mean ((7 - 1) / 2).
_SSIM_M2 = 4.0
_SSIM_M4 = 28.0
_SSIM_COVARIANCE_NORM = 49.0 / 48.0
_SSIM_C1 = 0.01**2
_SSIM_C2 = 0.03**2
_SSIM_CROP = 3
# Viewing fraction of the colour difference reported by accuracy_at_distance.
_CIEDE_FRACTION = 0.02


def _sigma(shape: tuple[int, ...], fraction: float) -> float:
    return float(fraction) * float(np.hypot(shape[0], shape[1]))


def _blur(image: np.ndarray, fraction: float) -> np.ndarray:
    """Full-resolution reference blur of :func:`viewing_blur` (no validation)."""
    sigma = _sigma(image.shape, fraction)
    image = np.ascontiguousarray(image, dtype=np.float32)
    if sigma == 0:
        return image.copy()
    return cv2.GaussianBlur(image, (0, 0), sigmaX=sigma, sigmaY=sigma,
                            borderType=cv2.BORDER_REFLECT)


class _Samples(NamedTuple):
    """A blurred image sampled every ``step`` pixels (the fast path of the accuracy measures).

    Sample ``(i, j)`` is the blurred image at pixel ``(i step + (step - 1) / 2,
    j step + (step - 1) / 2)``: the centre of the ``step x step`` block it stands for.
    ``values`` holds ``rows x cols`` samples covering the image (the last block may stick
    out of it) and, below and right of them, more samples of the reflected image, so that
    finite differences need no border rule there.
    """

    values: np.ndarray
    step: int
    shape: tuple[int, int]

    @property
    def inside(self) -> np.ndarray:
        """The ``rows x cols`` samples of blocks overlapping the image."""
        rows = -(-self.shape[0] // self.step)
        cols = -(-self.shape[1] // self.step)
        return self.values[:rows, :cols]


def _reduction(sigma: float) -> int:
    """Sampling step of the fast path: the largest odd ``f <= sigma / 3``, or 1 (full
    resolution) when that is below 3."""
    step = int(sigma // _LOW_SIGMA)
    step -= 1 - step % 2
    return step if step >= 3 else 1


def _blur_samples(image: np.ndarray, fraction: float) -> _Samples:
    """``G_sigma * image`` (reflected borders, as :func:`viewing_blur`) on a coarser grid.

    For ``sigma >= 9`` the image is filtered by a ``f x f`` box (``cv2.blur``, odd ``f``
    so that it is centred), averaged over ``f x f`` blocks (``cv2.INTER_AREA`` with the
    integer factor ``f``, the largest odd integer ``<= sigma / 3``) and blurred with
    ``sigma_f = sqrt(sigma^2 - 2 (f^2 - 1) / 12) / f`` samples: each box has a variance of
    ``(f^2 - 1) / 12`` pixels^2, so the three filters together have the variance of
    ``G_sigma`` (the boxes are narrow next to ``sigma``: the kernel is a Gaussian to a
    few 1e-6 relative), evaluated at the block centres. The result is band-limited
    (``sigma_f >= 3`` samples, its response at the sampling Nyquist frequency is below
    ``exp(-9 pi^2 / 2) = 5e-20``), so sampling loses nothing; what the decimation folds
    back comes from around multiples of ``2 pi / f``, where the two boxes have double
    zeros. (One box only, simple zeros, let aliasing reach -2 dB on a pair whose
    difference is pure high-pass detail, at 77 dB; with two it is below 0.01 dB.) The
    image is first extended by reflection below and to the right (top and left edges are
    block boundaries, where reflecting block averages is exact) far enough that the coarse
    blur never sees its own border inside the image. About ``f^2 / 2`` times less work
    than the full-resolution blur at ``sigma`` 15-60 px.
    """
    height, width = image.shape[:2]
    sigma = _sigma(image.shape, fraction)
    step = _reduction(sigma)
    if step == 1:
        return _Samples(_blur(image, fraction), 1, (height, width))
    image = np.ascontiguousarray(image, dtype=np.float32)
    low_sigma = float(np.sqrt(sigma * sigma - (step * step - 1) / 6.0)) / step
    extra = int(np.ceil(4.0 * low_sigma)) + 3
    rows = -(-height // step) + extra
    cols = -(-width // step) + extra
    padded = cv2.copyMakeBorder(image, 0, rows * step - height, 0, cols * step - width,
                                cv2.BORDER_REFLECT)
    padded = cv2.blur(padded, (step, step), borderType=cv2.BORDER_REFLECT)
    low = cv2.resize(padded, (cols, rows), interpolation=cv2.INTER_AREA)
    low = cv2.GaussianBlur(low, (0, 0), sigmaX=low_sigma, sigmaY=low_sigma,
                           borderType=cv2.BORDER_REFLECT)
    return _Samples(low, step, (height, width))


def _block_weights(length: int, step: int, start: int, stop: int) -> np.ndarray:
    """Share of each ``step``-pixel block's pixels lying in ``[start, stop)`` (1-D)."""
    first = np.arange(-(-length // step), dtype=np.float64) * step
    overlap = np.minimum(first + step, stop) - np.maximum(first, start)
    return np.clip(overlap, 0.0, None) / step


def _mean(samples: _Samples, values: np.ndarray, crop: int = 0) -> float:
    """Mean over the image pixels ``[crop, M - crop) x [crop, N - crop)`` of a smooth map
    given at the samples (``values``: ``rows x cols``, a function of ``samples.inside``).

    Each sample stands for its block, weighted by the share of the block inside the
    region (midpoint rule; exact up to the map's curvature over one block).
    """
    height, width = samples.shape
    row_w = _block_weights(height, samples.step, crop, height - crop)
    col_w = _block_weights(width, samples.step, crop, width - crop)
    total = row_w.sum() * col_w.sum()
    return float(row_w @ values.astype(np.float64) @ col_w / total)


def _psnr_samples(first: _Samples, second: _Samples) -> float:
    difference = first.inside.astype(np.float64) - second.inside
    mse = _mean(first, difference * difference)
    return float(10.0 * np.log10(1.0 / max(mse, _MSE_FLOOR)))


def _derivatives(values: np.ndarray, step: int) -> dict[str, np.ndarray]:
    """Partial derivatives per pixel, up to the third, of a smooth map sampled every ``step``.

    Keys name the axes differentiated (``"r"`` row, ``"c"`` column; ``""`` the map
    itself). Fourth-order central differences ``(x[i-2] - 8 x[i-1] + 8 x[i+1] - x[i+2])
    / 12``, composed for the higher orders (relative error ``w^4 / 30`` at ``w`` radians
    per sample: below 0.1% where a ``sigma_f >= 3`` Gaussian leaves energy), reflected
    borders (the blurred image is symmetric about its top and left edges; the samples
    extend past the others).
    """
    kernel = np.array([1.0, -8.0, 0.0, 8.0, -1.0]) / (12.0 * step)
    one = np.ones(1)

    def along(image: np.ndarray, axis: str) -> np.ndarray:
        kx, ky = (one, kernel) if axis == "r" else (kernel, one)
        return cv2.sepFilter2D(image, cv2.CV_64F, kx, ky, borderType=cv2.BORDER_REFLECT)

    out = {"": values.astype(np.float64)}
    for name in ("r", "c", "rr", "rc", "cc", "rrr", "rrc", "rcc", "ccc"):
        out[name] = along(out[name[:-1]], name[-1])
    return out


def _window_covariance(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> np.ndarray:
    """Covariance of two smooth maps over the SSIM window, from their derivatives.

    With ``x(p + d) = x + g.d + d'Hd / 2 + T(d, d, d) / 6`` over offsets ``d`` uniform on
    ``{-3..3}^2`` (per axis ``E d^2 = m2 = 4``, ``E d^4 = m4 = 28``, odd moments 0):
    ``cov = m2 ga.gb + (m4 - m2^2) / 4 (Ha_rr Hb_rr + Ha_cc Hb_cc) + m2^2 Ha_rc Hb_rc
    + m4 / 6 (ga_r Tb_rrr + ga_c Tb_ccc + ...) + m2^2 / 2 (ga_r Tb_rcc + ga_c Tb_rrc + ...)``
    (the last two symmetrised in ``a, b``), times the sample-covariance factor 49/48;
    the neglected terms are ``O((3 / sigma)^4)`` relative.
    """
    m2, m4 = _SSIM_M2, _SSIM_M4
    cov = m2 * (a["r"] * b["r"] + a["c"] * b["c"])
    cov += 0.25 * (m4 - m2 * m2) * (a["rr"] * b["rr"] + a["cc"] * b["cc"])
    cov += m2 * m2 * a["rc"] * b["rc"]
    for first, second in ((a, b), (b, a)):
        cov += m4 / 6.0 * (first["r"] * second["rrr"] + first["c"] * second["ccc"])
        cov += m2 * m2 / 2.0 * (first["r"] * second["rcc"] + first["c"] * second["rrc"])
    return cov * _SSIM_COVARIANCE_NORM


def _ssim_samples(first: _Samples, second: _Samples) -> float:
    """``structural_similarity(x, y, data_range=1)`` of two blurred images from samples.

    skimage's SSIM takes the means, variances and covariance over a 7 x 7 window
    (``use_sample_covariance``) and averages the SSIM map away from a 3-pixel border. A
    blurred image (``sigma >= 9``) is smooth over 7 pixels, so these window moments follow
    from its derivatives at the window centre (mean ``x + m2 (x_rr + x_cc) / 2``,
    :func:`_window_covariance`): the SSIM map is evaluated at the samples and averaged
    with :func:`_mean`. Against skimage at full resolution it is within 5e-5 (see
    :func:`accuracy_at_distance`); the first-order terms alone were 9e-4 off at
    ``sigma = 14.5``.
    """
    a = _derivatives(first.values, first.step)
    b = _derivatives(second.values, second.step)
    rows, cols = first.inside.shape
    a = {name: value[:rows, :cols] for name, value in a.items()}
    b = {name: value[:rows, :cols] for name, value in b.items()}
    mean_x = a[""] + 0.5 * _SSIM_M2 * (a["rr"] + a["cc"])
    mean_y = b[""] + 0.5 * _SSIM_M2 * (b["rr"] + b["cc"])
    var_x = _window_covariance(a, a)
    var_y = _window_covariance(b, b)
    cov = _window_covariance(a, b)
    c1, c2 = _SSIM_C1, _SSIM_C2
    ssim = ((2.0 * mean_x * mean_y + c1) * (2.0 * cov + c2)) / (
        (mean_x * mean_x + mean_y * mean_y + c1) * (var_x + var_y + c2)
    )
    return _mean(first, ssim, crop=_SSIM_CROP)


def viewing_blur(image: np.ndarray, fraction: float) -> np.ndarray:
    """Gaussian blur modelling a viewing distance, ``sigma = fraction * diagonal``.

    Parameters
    ----------
    image : (M, N) or (M, N, C) ndarray
        Float image.
    fraction : float
        Sigma as a fraction of the image diagonal ``sqrt(M^2 + N^2)``, >= 0
        (0 returns a copy). 0.02 on a 1024 x 768 image is a sigma of 25.6 px.

    Returns
    -------
    ndarray of image's shape, float32
        Blurred with reflected borders (``cv2.BORDER_REFLECT``).
    """
    if image.ndim not in (2, 3) or image.shape[0] == 0 or image.shape[1] == 0:
        msg = f"image must be a non-empty (M, N) or (M, N, C) array, got shape {image.shape}"
        raise ValueError(msg)
    check_non_negative(fraction, "fraction")
    return _blur(image, fraction)


def _psnr(first: np.ndarray, second: np.ndarray) -> float:
    mse = float(np.mean((first.astype(np.float64) - second) ** 2))
    return float(10.0 * np.log10(1.0 / max(mse, _MSE_FLOOR)))


def _fraction_key(fraction: float) -> str:
    return f"{fraction:g}"


def _luminance(samples: _Samples) -> _Samples:
    return samples._replace(values=luminance(samples.values))


def _luminance_scores(collage: _Samples, target: _Samples) -> tuple[float, float]:
    """PSNR and SSIM of two blurred luminance images (either sampling)."""
    if collage.step == 1:
        return (_psnr(collage.values, target.values),
                float(structural_similarity(collage.values, target.values, data_range=1.0)))
    return _psnr_samples(collage, target), _ssim_samples(collage, target)


def _ciede2000_mean(collage: _Samples, target: _Samples) -> float:
    """Mean CIEDE2000 difference of two blurred RGB images (either sampling)."""
    lab_c = rgb2lab(np.clip(collage.inside, 0.0, 1.0))
    lab_t = rgb2lab(np.clip(target.inside, 0.0, 1.0))
    difference = deltaE_ciede2000(lab_c, lab_t)
    if collage.step == 1:
        return float(np.mean(difference))
    return _mean(collage, difference)


def accuracy_at_distance(
    collage: np.ndarray,
    target: np.ndarray,
    *,
    fractions: Sequence[float] = (0.01, 0.02, 0.04),
) -> dict[str, Any]:
    """Accuracy of a collage as seen from a distance.

    For each viewing fraction, both images are blurred with
    :func:`viewing_blur` and compared on luminance ``Y`` (YIQ, ALGORITHM.md
    section 0): PSNR (data range 1) and SSIM
    (``skimage.metrics.structural_similarity``, ``data_range=1``). The mean
    CIEDE2000 difference (``skimage.color.deltaE_ciede2000`` on ``rgb2lab``) is
    taken after the 2% blur, whatever ``fractions`` holds.

    Blurs with ``sigma >= 9`` px (all three default fractions from about 640 x 640 px
    up) are computed on samples every ``f ~ sigma / 3`` pixels (:func:`_blur_samples`):
    the blurred images are band-limited, so their means over the image (PSNR, the mean
    colour difference) are those of the samples weighted by the share of each block in
    the image, and SSIM follows from the samples' derivatives (:func:`_ssim_samples`).
    Against the full-resolution computation (``viewing_blur`` then skimage) at
    1024 x 1024 (astronaut against copies with noise, a gain, an 8-pixel shift and a
    3-pixel blur; chelsea against astronaut; a real collage, before and after
    post-processing, against its target), 400 x 600, 1021 x 683 and 150 x 200: PSNR
    within 0.006 dB (the collages: 0.0004 dB), except 0.06 dB for the blurred copy at
    77 dB, whose difference is pure fine detail (what aliasing would fold back); SSIM
    within 6e-5; CIEDE2000 within 0.0005. The blurred samples are within 1.2e-4 of the
    full-resolution blur. On 1024 x 1024 it takes about 0.04 s instead of 1.9 s.

    Parameters
    ----------
    collage, target : (M, N, 3) ndarray
        RGB float images in [0, 1] of the same shape.
    fractions : sequence of float
        Blur sigmas as fractions of the image diagonal, each >= 0.

    Returns
    -------
    dict
        ``{"psnr_y": {"0.01": dB, ...}, "ssim_y": {"0.01": s, ...},
        "ciede2000_2pct": mean deltaE}``, keys formatted with ``{:g}``. PSNR is
        capped at 100 dB (MSE floored at 1e-10), so identical images give
        100.0 rather than inf and the dictionary stays strict JSON.
    """
    check_rgb_pair(collage, target, ("collage", "target"))
    if len(fractions) == 0:
        msg = "fractions must name at least one viewing fraction"
        raise ValueError(msg)
    for fraction in fractions:
        check_non_negative(fraction, "fraction")

    # The blur is linear, so the luminance of the blurred colour image (needed anyway for
    # the colour difference) is the blurred luminance; other fractions blur Y only.
    colour = (_blur_samples(collage, _CIEDE_FRACTION), _blur_samples(target, _CIEDE_FRACTION))
    collage_y, target_y = luminance(collage), luminance(target)
    psnr: dict[str, float] = {}
    ssim: dict[str, float] = {}
    for fraction in fractions:
        if fraction == _CIEDE_FRACTION:
            pair = (_luminance(colour[0]), _luminance(colour[1]))
        else:
            pair = (_blur_samples(collage_y, fraction), _blur_samples(target_y, fraction))
        key = _fraction_key(fraction)
        psnr[key], ssim[key] = _luminance_scores(*pair)
    ciede = _ciede2000_mean(*colour)
    return {"psnr_y": psnr, "ssim_y": ssim, "ciede2000_2pct": ciede}


def _centroids(labels: np.ndarray, areas: np.ndarray, count: int) -> np.ndarray:
    rows, cols = np.indices(labels.shape)
    flat = labels.ravel()
    safe = np.maximum(areas, 1)
    centroid_r = np.bincount(flat, weights=rows.ravel(), minlength=count) / safe
    centroid_c = np.bincount(flat, weights=cols.ravel(), minlength=count) / safe
    return np.stack([centroid_r, centroid_c], axis=1)


def tile_statistics(labels: np.ndarray, photo_ids: np.ndarray) -> dict[str, Any]:
    """Counts and sizes of the tiles of a collage and how often photos repeat.

    Parameters
    ----------
    labels : (H, W) int ndarray
        Tile index of every pixel, in ``[0, K)``.
    photo_ids : (K,) int ndarray
        Library photo placed in each tile.

    Returns
    -------
    dict
        ``tile_count`` (K), ``empty_tiles`` (labels with no pixel),
        ``area_px`` with ``min``, ``p10``, ``median``, ``mean``, ``p90``, ``max``
        over all K tiles (pixels), ``median_area_cells`` (median area over a
        32 x 32 cell), ``distinct_photos``, ``repeats`` (tiles whose photo is
        also placed in another tile) and ``nearest_repeat_px``: the smallest
        distance between the centroids (row, col) of two non-empty tiles
        sharing a photo, or ``None`` if no photo repeats.
    """
    check_labels(labels, non_negative=True)
    photo_ids = np.asarray(photo_ids)
    if photo_ids.ndim != 1 or photo_ids.size == 0:
        msg = f"photo_ids must be a non-empty (K,) array, got shape {photo_ids.shape}"
        raise ValueError(msg)
    if not np.issubdtype(photo_ids.dtype, np.integer):
        msg = f"photo_ids must be integers, got dtype {photo_ids.dtype}"
        raise ValueError(msg)
    count = int(photo_ids.size)
    if labels.max() >= count:
        msg = f"labels must be < len(photo_ids) = {count}, got maximum {labels.max()}"
        raise ValueError(msg)

    areas = np.bincount(labels.ravel(), minlength=count)
    _, inverse, uses = np.unique(photo_ids, return_inverse=True, return_counts=True)
    repeated = uses[inverse] > 1

    nearest: float | None = None
    candidates = repeated & (areas > 0)
    if np.count_nonzero(candidates) > 1:
        centroids = _centroids(labels, areas, count)
        groups = inverse[candidates]
        points = centroids[candidates]
        order = np.argsort(groups, kind="stable")
        groups, points = groups[order], points[order]
        starts = np.flatnonzero(np.r_[True, groups[1:] != groups[:-1]])
        ends = np.r_[starts[1:], groups.size]
        best = np.inf
        for start, end in zip(starts, ends, strict=True):
            if end - start > 1:
                best = min(best, float(pdist(points[start:end]).min()))
        nearest = None if np.isinf(best) else best

    percentiles = np.percentile(areas, [10, 50, 90])
    return {
        "tile_count": count,
        "empty_tiles": int(np.count_nonzero(areas == 0)),
        "area_px": {
            "min": int(areas.min()),
            "p10": float(percentiles[0]),
            "median": float(percentiles[1]),
            "mean": float(areas.mean()),
            "p90": float(percentiles[2]),
            "max": int(areas.max()),
        },
        "median_area_cells": float(percentiles[1] / _CELL_AREA),
        "distinct_photos": int(uses.size),
        "repeats": int(np.count_nonzero(repeated)),
        "nearest_repeat_px": nearest,
    }


def _high_pass(y: np.ndarray, sigma: float) -> np.ndarray:
    """``D = Y - G_sigma(Y)``, reflected borders; float64."""
    return (y - _low_pass(y, sigma)).astype(np.float64)


def _low_pass(y: np.ndarray, sigma: float) -> np.ndarray:
    """``G_sigma(Y)`` of an (M, N) image, reflected borders.

    Below :data:`_REDUCED_LOW_PASS` px (every sigma of a collage under 1,536 px) the
    Gaussian runs at full resolution; above it the kernel's cost grows with sigma
    (a 4096 px collage's detail band is sigma 64: a 513-tap kernel), so the image is
    area-averaged by ``f = sigma // 8``, blurred there by ``sqrt(sigma^2 - f^2 / 12) / f``
    (the averaging boxes' variance taken off) and brought back bilinearly: a smooth
    field sampled 8 times per sigma, within 0.2% of the image's range of the full blur
    (issue 15: the metrics of a 4096 px collage took longer than its matching).
    """
    if sigma < _REDUCED_LOW_PASS:
        return cv2.GaussianBlur(y, (0, 0), sigmaX=sigma, sigmaY=sigma,
                                borderType=cv2.BORDER_REFLECT)
    step = int(sigma // 8)
    height, width = y.shape
    small = cv2.resize(y, (-(-width // step), -(-height // step)), interpolation=cv2.INTER_AREA)
    small_sigma = float(np.sqrt(sigma * sigma - step * step / 12.0)) / step
    small = cv2.GaussianBlur(small, (0, 0), sigmaX=small_sigma, sigmaY=small_sigma,
                             borderType=cv2.BORDER_REFLECT)
    return cv2.resize(small, (width, height), interpolation=cv2.INTER_LINEAR)


def detail_correlation(
    result: np.ndarray,
    source_rendering: np.ndarray,
    labels: np.ndarray,
    *,
    sigma: float = 2.0,
) -> np.ndarray:
    """Per-tile Pearson correlation of the high-pass detail of two renderings.

    The detail of an image is ``D = Y - G_sigma(Y)`` of its luminance (sigma in
    pixels, reflected borders). For every tile ``k`` the correlation of
    ``D(result)`` and ``D(source_rendering)`` over the pixels labelled ``k`` is
    returned: 1 when the tile's photo detail survived, ~0 when it was replaced.
    Computed with ``np.bincount`` (two passes: means, then centred moments).

    Parameters
    ----------
    result : (M, N, 3) ndarray
        The post-processed collage, RGB in [0, 1].
    source_rendering : (M, N, 3) ndarray
        Each tile's photo placed as in the collage (the uncorrected collage).
    labels : (M, N) int ndarray
        Tile index of every pixel, >= 0; ``K = labels.max() + 1``.
    sigma : float
        Gaussian sigma of the high-pass, > 0.

    Returns
    -------
    (K,) float64 ndarray
        Correlation in [-1, 1]. A tile whose detail is flat in both images
        scores 1.0, flat in only one 0.0; a label with no pixel is NaN.
    """
    n, var_r, var_s, cov = _detail_moments(result, source_rendering, labels, sigma)
    flat_r = var_r <= _FLAT_VARIANCE
    flat_s = var_s <= _FLAT_VARIANCE
    denominator = np.sqrt(np.where(flat_r | flat_s, 1.0, var_r * var_s))
    correlation = np.clip(cov / denominator, -1.0, 1.0)
    correlation = np.where(flat_r | flat_s, np.where(flat_r & flat_s, 1.0, 0.0), correlation)
    return np.where(n > 0, correlation, np.nan)


def _detail_moments(result: np.ndarray, source_rendering: np.ndarray, labels: np.ndarray,
                    sigma: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`_tile_moments` of the two renderings' high-pass luminance (validated)."""
    check_rgb_pair(result, source_rendering, ("result", "source_rendering"))
    check_labels(labels, shape=result.shape[:2], non_negative=True)
    check_positive(sigma, "sigma")
    return _tile_moments(_high_pass(luminance(result), sigma),
                         _high_pass(luminance(source_rendering), sigma), labels)


def _tile_moments(first: np.ndarray, second: np.ndarray, labels: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per tile: pixel count, variances of two maps and their covariance (``np.bincount``,
    two passes: means, then centred moments)."""
    count = int(labels.max()) + 1
    flat = labels.ravel()
    a, b = first.ravel(), second.ravel()
    n = np.bincount(flat, minlength=count).astype(np.float64)
    safe_n = np.maximum(n, 1.0)
    centred_a = a - (np.bincount(flat, weights=a, minlength=count) / safe_n)[flat]
    centred_b = b - (np.bincount(flat, weights=b, minlength=count) / safe_n)[flat]
    var_a = np.bincount(flat, weights=centred_a * centred_a, minlength=count) / safe_n
    var_b = np.bincount(flat, weights=centred_b * centred_b, minlength=count) / safe_n
    cov = np.bincount(flat, weights=centred_a * centred_b, minlength=count) / safe_n
    return n, var_a, var_b, cov


#: Band of the detail a person sees of a photo at screen size: luminance structure up to
#: this share of the working image's long side (16 px at 1024 px: an eye, a window, a
#: leaf; the 2 px band of :func:`detail_correlation` is the texture the correction
#: keeps by construction and scores ~1 everywhere).
RETENTION_SHARE = 1.0 / 64.0


def detail_retention(
    result: np.ndarray,
    source_rendering: np.ndarray,
    labels: np.ndarray,
    *,
    sigma: float | None = None,
) -> np.ndarray:
    """Per tile, how much of its photo's own detail survives at screen size (issue 14).

    The regression slope of the result's detail on the photo's,
    ``cov(D_r, D_s) / var(D_s)`` over the tile's pixels, with ``D = Y - G_sigma(Y)``
    (sigma default :data:`RETENTION_SHARE` of the long side). Unlike
    :func:`detail_correlation`, which is 1 for a photo whose contrast the
    correction flattened to a tenth (the same detail, fainter), the slope is the
    share of the detail's AMPLITUDE kept along the photo's own pattern: 1 kept,
    0.3 washed out to 30% (a smear), 0 replaced; a correction that adds contrast
    scores above 1. Clipped at 0 below; a tile whose photo shows no detail scores 1.

    Returns
    -------
    (K,) float64 ndarray
        NaN for a label with no pixel.
    """
    if sigma is None:
        sigma = max(1.0, RETENTION_SHARE * max(result.shape[:2]))
    n, _, var_s, cov = _detail_moments(result, source_rendering, labels, sigma)
    flat_s = var_s <= _FLAT_VARIANCE
    slope = np.where(flat_s, 1.0, np.maximum(cov, 0.0) / np.where(flat_s, 1.0, var_s))
    return np.where(n > 0, slope, np.nan)


def collage_metrics(
    result: np.ndarray,
    target: np.ndarray,
    labels: np.ndarray,
    photo_ids: np.ndarray,
    *,
    uncorrected: np.ndarray | None = None,
) -> dict[str, Any]:
    """All measures of one collage pass, ready for ``json.dumps``.

    Parameters
    ----------
    result : (M, N, 3) ndarray
        The collage to judge (post-processed or not), RGB in [0, 1].
    target : (M, N, 3) ndarray
        The target image.
    labels : (M, N) int ndarray
        Tile index of every pixel, in ``[0, K)``.
    photo_ids : (K,) int ndarray
        Library photo placed in each tile.
    uncorrected : (M, N, 3) ndarray, optional
        The collage before post-processing. When given, its own accuracy is
        reported (the matching is judged by it, ALGORITHM.md note after
        section 7) and the per-tile detail correlation and retention of ``result``
        with it.

    Returns
    -------
    dict
        ``accuracy`` (:func:`accuracy_at_distance` of ``result``), ``tiles``
        (:func:`tile_statistics`) and, with ``uncorrected``,
        ``accuracy_uncorrected``, ``detail_correlation`` with ``median``,
        ``mean``, ``min`` and ``p10`` over the non-empty tiles, and
        ``detail_retention`` (:func:`detail_retention`) with ``median``, ``p10``,
        ``area_mean`` (area-weighted, each tile's share capped at 1) and
        ``area_share_half_kept`` (share of the area in tiles keeping at least half).
    """
    check_rgb_pair(result, target, ("result", "target"))
    check_labels(labels, shape=result.shape[:2], non_negative=True)
    if uncorrected is not None:
        check_rgb_pair(result, uncorrected, ("result", "uncorrected"))

    metrics: dict[str, Any] = {
        "accuracy": accuracy_at_distance(result, target),
        "tiles": tile_statistics(labels, photo_ids),
    }
    if uncorrected is not None:
        metrics["accuracy_uncorrected"] = accuracy_at_distance(uncorrected, target)
        correlation = detail_correlation(result, uncorrected, labels)
        correlation = correlation[np.isfinite(correlation)]
        metrics["detail_correlation"] = {
            "median": float(np.median(correlation)),
            "mean": float(np.mean(correlation)),
            "min": float(np.min(correlation)),
            "p10": float(np.percentile(correlation, 10)),
        }
        retention = detail_retention(result, uncorrected, labels)
        areas = np.bincount(labels.ravel(), minlength=retention.size).astype(np.float64)
        kept = np.isfinite(retention)
        retention, areas = retention[kept], areas[kept]
        metrics["detail_retention"] = {
            "median": float(np.median(retention)),
            "area_mean": float(np.sum(np.minimum(retention, 1.0) * areas) / areas.sum()),
            "p10": float(np.percentile(retention, 10)),
            "area_share_half_kept": float(areas[retention >= 0.5].sum() / areas.sum()),
        }
    return metrics


def discernibility_shares(
    recognised: np.ndarray,
    labels: np.ndarray,
    levels: np.ndarray,
) -> dict[str, Any]:
    """Shares of a collage in tiles whose source photo can be recognised.

    Parameters
    ----------
    recognised : (K,) bool ndarray
        Per tile, whether its photo was found again from what it shows
        (:func:`worker.engine.recognition.recognise_tiles`).
    labels : (H, W) int ndarray
        Tile index of every pixel, in ``[0, K)``: a tile's area is its pixel count.
    levels : (K,) int ndarray
        The refinement level that made each tile (0 = the first tiling).

    Returns
    -------
    dict
        ``area_share`` (share of the collage's pixels in recognised tiles),
        ``tile_share``, ``tiles``, ``recognised_tiles`` and ``levels``: per level
        (``"0"``, ``"1"``...) the same ``area_share`` (of that level's own area),
        ``tile_share``, ``tiles``, ``recognised_tiles``, and ``collage_share`` (the
        share of the collage's area in that level's tiles), so that the sum over the
        levels of ``area_share * collage_share`` is the collage's ``area_share``.
    """
    check_labels(labels, non_negative=True)
    recognised = np.asarray(recognised, dtype=bool)
    levels = np.asarray(levels)
    count = recognised.size
    if levels.shape != (count,) or count == 0 or labels.max() >= count:
        msg = (f"recognised and levels must be (K,) arrays over the labels' tiles, got "
               f"{recognised.shape} and {levels.shape} for labels up to {labels.max()}")
        raise ValueError(msg)
    areas = np.bincount(labels.ravel(), minlength=count).astype(np.float64)
    total = float(areas.sum())

    def shares(selected: np.ndarray) -> dict[str, Any]:
        area = float(areas[selected].sum())
        return {
            "area_share": float(areas[selected & recognised].sum() / area) if area else 0.0,
            "tile_share": float(np.mean(recognised[selected])) if selected.any() else 0.0,
            "tiles": int(np.count_nonzero(selected)),
            "recognised_tiles": int(np.count_nonzero(selected & recognised)),
        }

    every = np.ones(count, dtype=bool)
    by_level = {}
    for level in np.unique(levels):
        selected = levels == level
        by_level[str(int(level))] = {**shares(selected),
                                     "collage_share": float(areas[selected].sum() / total)}
    return {**shares(every), "levels": by_level}
