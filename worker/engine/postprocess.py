"""Colour correction of a finished collage (thesis chapter 6, ALGORITHM.md section 7).

The collage ``C`` is split into an object (base) layer and a texture (detail)
layer, ``C = C_B + C_D`` (eq 6.1), by an edge-preserving smoothing that also
removes high-contrast texture (:func:`texture_simplify`, eq 6.12-6.13). The
base is replaced by the target ``T`` filtered across the collage's objects,
``P_B = B_cross(T, C_B)`` (:func:`new_base`, eq 6.6), so that the target's low
frequencies take the shapes of the photos' objects while the target's own
edges and details do not pass. Fine target detail only comes in bent along the
collage's own details and where the collage is already textured,
``P_0 = tau(C) [B_cross(T, C) - G_r(T)]`` (:func:`detail_enhancement`, eq 6.8).
The result is ``P_final = P_B' + C_D + P_0`` (eq 6.9), the old base blended
back in, ``P_B' = b P_B + (1 - b) C_B`` (thesis 7.2.14: the new base about twice
as prominent as the old, ``b = 2/3``); see :func:`postprocess`.

Filters
-------
The thesis uses (cross-)bilateral filters throughout. A windowed joint bilateral
filter at tile scale (radii of 30-100 px) costs seconds per megapixel and grows
with the square of the window, so each step uses the fastest filter that
behaves like it there:

- :func:`texture_simplify` uses the domain transform
  (``cv2.ximgproc.dtFilter``, recursive mode ``DTF_RF``; Gastal and Oliveira
  2011), whose cost does not depend on the radius. Guided by the simplified
  image ``I'`` it gives the same flat, edge-bounded abstraction as a joint
  bilateral filter with that guide (compared side by side on sample photos;
  the final per-tile detail correlation differed by 0.01, 0.96 against 0.97).
- :func:`new_base` uses the guided filter (``cv2.ximgproc.guidedFilter``; He
  et al. 2013) with ``C_B`` as the guide. Its output is, around every pixel, an
  affine function of the guide whose coefficients are box-averaged at the tile
  scale: all its fine structure comes from the collage, none from the target.
  It looks like the joint bilateral ``B_cross(T, C_B)``. The domain transform
  was rejected here: its edge distance accumulates along the collage's smooth
  shading, its effective radius shrinks there, and the target's face showed
  through ``P_B`` on the sample photos.
- :func:`detail_enhancement` uses ``cv2.ximgproc.jointBilateralFilter`` (the
  window is small, so it is cheap) because its spatial kernel is exactly the
  truncated Gaussian of ``cv2.GaussianBlur`` with the same window: where the
  collage has no detail, ``B_cross(T, C) - G_r(T)`` is then exactly 0, so no
  target detail leaks in there.

Colour space
------------
Guides and texture contrast are computed in YIQ (ALGORITHM.md section 0): the
guides' colour distance is then dominated by luminance, where the objects'
edges are, chrominance edges count less, and ``tau`` is the texture contrast of
``Y``. The layers themselves are combined in RGB: every filter is linear in the
image it filters (the guide fixes the weights), so filtering R, G, B or Y, I, Q
gives the same result. ``P_0`` is luminance only (equal in R, G and B, which
changes Y and leaves I and Q alone since the Y column of YIQ -> RGB is all
ones): fine chrominance detail would show as colour fringes.

A radius ``r`` means a spatial sigma of ``r / 2``, the convention of ``G_r`` in
``features.gaussian_blur``.
"""

from __future__ import annotations

from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor

import cv2
import numpy as np

from worker.engine._checks import (
    check_finite_real,
    check_float_rgb,
    check_float_rgb_pair,
    check_image_2d,
    check_labels,
    check_non_negative,
    check_positive,
    check_texture_radius,
    check_unit,
)
from worker.engine.color import luminance, rgb_to_yiq
from worker.engine.features import median_filter, texture_contrast

__all__ = [
    "FINE_RATIO",
    "detail_enhancement",
    "fine_weight",
    "guided_in_bands",
    "new_base",
    "postprocess",
    "repair_weight",
    "structure_fill",
    "validate_settings",
    "texture_simplify",
]

# tau is divided by this percentile of itself, floored at _TAU_FLOOR (a luminance
# contrast), and clipped to [0, 1]: the most textured 5% of the image count as fully
# textured, and a nearly flat image is not inflated to full texture.
_TAU_PERCENTILE = 95.0
_TAU_FLOOR = 0.02
# Domain-transform iterations (3 is the authors' recommendation).
_DT_ITERATIONS = 3
_DEFAULT_RANGE_SIGMA = 0.1

#: Above this many pixels (a 1,400 px square) the new base's guided filter runs in bands
#: of rows (:func:`guided_in_bands`); a 1024 px collage is filtered whole.
_BAND_PIXELS = 2_000_000


def _texture_weight(y: np.ndarray, radius: int) -> np.ndarray:
    """Texture contrast ``tau_r(Y)`` (eq 3.1) normalised to [0, 1].

    Divided by its 95th percentile (at least 0.02, a faint texture) and clipped.
    """
    tau = texture_contrast(y, radius)
    reference = max(float(np.percentile(tau, _TAU_PERCENTILE)), _TAU_FLOOR)
    return np.clip(tau * np.float32(1.0 / reference), 0.0, 1.0)


def _wide_blur(image: np.ndarray, radius: float) -> np.ndarray:
    """``G_R`` (sigma ``R / 2``) of an (M, N, C) image, computed at reduced resolution.

    The image is area-averaged by a factor ``f ~ sigma / 4``, blurred with the
    remaining sigma and brought back by bilinear interpolation: a smooth
    approximation of the full-resolution blur (used only as a guide) at a
    fraction of its cost for the tile-scale radii.
    """
    sigma = radius / 2.0
    factor = int(sigma // 4.0)
    rows, cols = image.shape[:2]
    if factor < 2 or min(rows, cols) < 4 * factor:
        return cv2.GaussianBlur(image, (0, 0), sigmaX=sigma, sigmaY=sigma,
                                borderType=cv2.BORDER_REFLECT)
    small = cv2.resize(image, (-(-cols // factor), -(-rows // factor)),
                       interpolation=cv2.INTER_AREA)
    # Area averaging already spreads by a box of width f (variance f^2 / 12).
    rest = np.sqrt(max(sigma**2 - factor**2 / 12.0, 0.25)) / factor
    small = cv2.GaussianBlur(small, (0, 0), sigmaX=rest, sigmaY=rest,
                             borderType=cv2.BORDER_REFLECT)
    return cv2.resize(small, (cols, rows), interpolation=cv2.INTER_LINEAR)


def _simplified_guide(yiq: np.ndarray, tau: np.ndarray, texture_radius: int,
                      radius: float) -> np.ndarray:
    """``I' = (1 - tau) I + tau G_R(I)`` per YIQ channel (eq 6.13), with ``I = M(C, r_tau)``."""
    median = np.dstack([median_filter(yiq[..., k], texture_radius) for k in range(3)])
    blurred = _wide_blur(yiq, radius)
    return median + tau[..., None] * (blurred - median)


def texture_simplify(
    image: np.ndarray,
    *,
    radius: float,
    range_sigma: float = _DEFAULT_RANGE_SIGMA,
    texture_radius: int | None = None,
) -> np.ndarray:
    """Object layer ``C_B = TextureSimplify(C)``: textures removed, object edges kept.

    A cross filter of the image whose edge term comes from
    ``I' = (1 - tau(C)) I + tau(C) G_R(I)`` (eq 6.12-6.13), ``G_R`` the Gaussian
    at the filter's own radius. Where the image is textured the guide is its
    blur, so texture edges, even high-contrast ones, no longer stop the
    smoothing; clean step edges, where ``tau ~ 0`` (``features.texture_contrast``),
    stay in the guide and are kept. ``I`` is the median ``M(C, r_tau)`` rather
    than ``C`` itself: sparse fine details (stars, thin lines, single hairs)
    raise no median-based ``tau`` but should go to the detail layer too; the
    median removes them from the guide while keeping step edges. The smoothing
    is the domain transform (``cv2.ximgproc.dtFilter``, recursive mode) guided
    by ``I'`` in YIQ; see the module notes.

    Parameters
    ----------
    image : (M, N, 3) ndarray
        The collage ``C``, RGB float in [0, 1].
    radius : float
        Smoothing radius ``R`` in pixels (spatial sigma ``R / 2``), on the
        order of the tiles; > 0.
    range_sigma : float
        Edge sensitivity in YIQ units, > 0: an edge of height ``h`` in the guide
        stops the smoothing as much as a distance of ``h / range_sigma``
        spatial sigmas.
    texture_radius : int, optional
        Radius ``r_tau`` of ``tau`` and of the guide's median; default
        ``max(2, round(radius / 8))``.

    Returns
    -------
    (M, N, 3) float32 ndarray
        ``C_B``; the detail layer is ``C_D = image - C_B``.
    """
    collage = check_float_rgb(image, "image")
    check_positive(radius, "radius")
    check_positive(range_sigma, "range_sigma")
    check_texture_radius(texture_radius)
    if texture_radius is None:
        texture_radius = max(2, round(radius / 8))

    yiq = rgb_to_yiq(collage)
    tau = _texture_weight(yiq[..., 0], int(texture_radius))
    guide = _simplified_guide(yiq, tau, int(texture_radius), radius)
    return cv2.ximgproc.dtFilter(
        guide, collage, radius / 2.0, range_sigma,
        mode=cv2.ximgproc.DTF_RF, numIters=_DT_ITERATIONS,
    )


def new_base(
    target: np.ndarray,
    collage_base: np.ndarray,
    *,
    radius: float,
    range_sigma: float = _DEFAULT_RANGE_SIGMA,
) -> np.ndarray:
    """New base layer ``P_B = B_cross(T, C_B)`` (eq 6.6).

    The target smoothed at tile scale with the collage's object layer as the
    edge guide: its low frequencies follow the photos' objects, and its own
    detail and edges do not survive. Guided filter
    (``cv2.ximgproc.guidedFilter``, guide ``C_B`` in YIQ, box radius
    ``radius / 2``, an effective spatial sigma of about ``0.4 radius``,
    regularisation ``range_sigma ** 2``): around every pixel the output is an
    affine function of the guide with coefficients smoothed at that radius, so
    every fine structure in ``P_B`` is the collage's; see the module notes.

    Parameters
    ----------
    target : (M, N, 3) ndarray
        The target ``T``, RGB float in [0, 1].
    collage_base : (M, N, 3) ndarray
        ``C_B`` from :func:`texture_simplify`, same shape.
    radius : float
        Smoothing radius in pixels, > 0: on the order of the most prominent
        tiles (thesis 7.2.14), so that the target is strongly smoothed.
    range_sigma : float
        Edge sensitivity in YIQ units, > 0: guide variations well below it are
        smoothed over, those well above it are followed.

    Returns
    -------
    (M, N, 3) float32 ndarray
    """
    target_rgb, base = check_float_rgb_pair(target, collage_base, ("target", "collage_base"))
    check_positive(radius, "radius")
    check_positive(range_sigma, "range_sigma")
    box_radius = max(1, round(radius / 2.0))
    return guided_in_bands(rgb_to_yiq(base), target_rgb, box_radius, range_sigma**2)


def guided_in_bands(guide: np.ndarray, source: np.ndarray, radius: int, eps: float,
                    *, band_pixels: int = _BAND_PIXELS) -> np.ndarray:
    """``cv2.ximgproc.guidedFilter(guide, source, radius, eps)`` (the filter of eq 6.6)
    computed in bands of rows when the image has more than ``band_pixels`` pixels.

    The guided filter takes two box means of radius ``radius`` (its coefficients, then
    their means), so an output pixel depends only on the rows within ``2 radius`` of
    it: each band is filtered with that many rows of its neighbours around it and
    keeps its own rows, the same values as the whole image's filter up to float
    rounding, with the filter's ~30 working planes a band's size instead of the
    image's (issue 15: bounded memory at large working sizes). Returns float32.
    """
    height, width = guide.shape[:2]
    if height * width <= band_pixels:
        return cv2.ximgproc.guidedFilter(guide, source, radius, eps)
    halo = 2 * radius + 1
    rows = max(halo, band_pixels // width)
    out = np.empty(source.shape, np.float32)
    for r0 in range(0, height, rows):
        r1 = min(height, r0 + rows)
        a0, a1 = max(0, r0 - halo), min(height, r1 + halo)
        band = cv2.ximgproc.guidedFilter(guide[a0:a1], source[a0:a1], radius, eps)
        out[r0:r1] = band[r0 - a0:r1 - a0]
    return out


def _bent_detail(target_y: np.ndarray, collage_y: np.ndarray, radius: float,
                 range_sigma: float) -> np.ndarray:
    """``B_cross(T, C) - G_r(T)`` on luminance, with one and the same spatial kernel."""
    sigma = radius / 2.0
    window = 2 * int(np.ceil(2.0 * sigma)) + 1
    # jointBilateralFilter weights its square window with the same truncated Gaussian
    # as GaussianBlur with ksize = window (bit-equal on a constant guide).
    crossed = cv2.ximgproc.jointBilateralFilter(
        collage_y, target_y, window, range_sigma, sigma, borderType=cv2.BORDER_REFLECT,
    )
    low = cv2.GaussianBlur(target_y, (window, window), sigma, borderType=cv2.BORDER_REFLECT)
    return crossed - low


def detail_enhancement(
    target: np.ndarray,
    collage: np.ndarray,
    *,
    radius_small: float,
    amount: float = 1.0,
    range_sigma: float = _DEFAULT_RANGE_SIGMA,
    texture_radius: int | None = None,
) -> np.ndarray:
    """Target detail bent into the collage's own detail, ``P_0`` (eq 6.8).

    ``P_0 = amount * tau(C) * [B_cross(T, C) - G_r(T)]`` on luminance: the
    target is filtered at a small radius across the collage (joint bilateral,
    guide ``Y(C)``) and its Gaussian low-pass at the same radius is taken
    away. Where the collage is flat within the window the two filters are the
    same (same truncated Gaussian kernel) and the difference is exactly 0;
    where it has detail, the difference is the target's variation across the
    collage's own edges, "as a scene is distorted when viewed through textured
    glass" (thesis 6.3.1). ``tau(C)`` in [0, 1] keeps it to where the collage is
    textured.

    Parameters
    ----------
    target : (M, N, 3) ndarray
        The target ``T``, RGB float in [0, 1].
    collage : (M, N, 3) ndarray
        The collage ``C``, same shape.
    radius_small : float
        Radius ``r`` of the detail scale in pixels (sigma ``r / 2``, a window of
        +-2 sigma, i.e. +-r), > 0. The joint bilateral filter's cost grows with
        the square of the window: about 0.1 s at ``r = 4`` on 1024 x 768.
    amount : float
        Multiplier, >= 0 (0 gives zeros).
    range_sigma : float
        Range sigma of the joint bilateral filter on ``Y(C)``, > 0.
    texture_radius : int, optional
        Radius of ``tau(C)``; default ``max(2, round(radius_small))``.

    Returns
    -------
    (M, N, 3) float32 ndarray
        A luminance-only detail: the three channels are equal, so adding it
        changes Y and leaves I and Q unchanged.
    """
    target_rgb, collage_rgb = check_float_rgb_pair(target, collage, ("target", "collage"))
    check_positive(radius_small, "radius_small")
    check_non_negative(amount, "amount")
    check_positive(range_sigma, "range_sigma")
    check_texture_radius(texture_radius)
    if texture_radius is None:
        texture_radius = max(2, round(radius_small))

    collage_y = luminance(collage_rgb)
    detail = _bent_detail(luminance(target_rgb), collage_y, radius_small, range_sigma)
    tau = _texture_weight(collage_y, int(texture_radius))
    out = np.float32(amount) * tau * detail
    return np.repeat(out[..., None], 3, axis=2)


# structure_fill: the target's shapes between these scales, as shares of the correction's
# scale (its band sits between the grain of the photos' texture and the new base's box),
# and the band contrast (luminance) from which a shape counts fully as a structure.
_FILL_SMALL = 0.125
_FILL_LARGE = 0.5
_FILL_FULL_CONTRAST = 0.15


def _band(image: np.ndarray, small: float, large: float) -> np.ndarray:
    """``G_small(I) - G_large(I)`` (sigmas in pixels), the shapes between the two scales."""
    fine = cv2.GaussianBlur(image, (0, 0), small, borderType=cv2.BORDER_REFLECT)
    return fine - _wide_blur(image, 2.0 * large)


def structure_fill(
    target: np.ndarray,
    corrected: np.ndarray,
    *,
    scale: float,
    amount: float = 1.0,
) -> np.ndarray:
    """The target's own strong shapes that the corrected collage lacks (issue 14, not in
    the thesis): ``amount * g(T) * band(T - P)``, to be added to ``P``.

    ``band(X) = G_s(X) - G_l(X)`` keeps the shapes between ``s = scale / 8`` (above the
    photos' texture grain) and ``l = scale / 2`` (the new base's box, eq 6.6, below which
    ``P_B`` cannot follow the target: it is an affine function of the photos' objects
    there). ``g(T) = clip(|band(Y(T))| / 0.15, 0, 1)`` gates it to where the *target*
    itself has a strong shape at that scale (a penguin's black cap and flippers, a dark
    branch, a horizon): a photo's own object over a flat part of the target has
    ``g = 0`` and is never painted over. The fill is smooth at scale ``s``, so the
    photos' texture ``C_D`` passes through unchanged; only their shading bends.

    Returns an (M, N, 3) float32 RGB change.
    """
    target_rgb, corrected_rgb = check_float_rgb_pair(target, corrected, ("target", "corrected"))
    check_positive(scale, "scale")
    check_non_negative(amount, "amount")
    small, large = max(1.0, _FILL_SMALL * scale), max(2.0, _FILL_LARGE * scale)
    shape_contrast = np.abs(_band(luminance(target_rgb), small, large))
    gate = np.clip(shape_contrast * np.float32(1.0 / _FILL_FULL_CONTRAST), 0.0, 1.0)
    missing = _band(target_rgb - corrected_rgb, small, large)
    return (np.float32(amount) * gate[..., None] * missing).astype(np.float32)


#: The smallest tiles are corrected at the prominent tiles' scale over this (issue 14).
FINE_RATIO = 3.0
#: Sigma in pixels softening the blend of the two scales across tile edges.
_FINE_SOFTEN = 3.0


def fine_weight(labels: np.ndarray, prominent_radius: float, *,
                ratio: float = FINE_RATIO) -> np.ndarray:
    """Per pixel, the share of the colour correction made at ``scale / ratio`` (issue 14,
    not in the thesis): ``w = clip(ln(R / r) / ln(ratio), 0, 1)``, ``r = sqrt(area / pi)``
    the equivalent radius of the pixel's tile and ``R`` the prominent tiles'.

    The thesis sets one scale, on the order of the most prominent tiles (6.3); a
    refinement tile ``ratio`` times smaller sits where the target has detail at its own
    size, and at the prominent scale the new base (eq 6.6) averages that detail away
    over it. Tiles of the prominent size or larger get ``w = 0`` (the thesis's
    correction). ``w`` is softened by a Gaussian of 3 px so the two corrections meet
    without a step at tile edges. Returns an (H, W) float32 map.
    """
    labels = check_labels(labels, non_negative=True)
    check_positive(prominent_radius, "prominent_radius")
    if ratio <= 1:
        msg = f"ratio must be > 1, got {ratio}"
        raise ValueError(msg)
    radius = np.sqrt(np.bincount(labels.ravel()) / np.pi)[labels]
    share = np.log(prominent_radius / np.maximum(radius, 1.0)) / np.log(ratio)
    weight = np.clip(share, 0.0, 1.0).astype(np.float32)
    return np.clip(cv2.GaussianBlur(weight, (0, 0), _FINE_SOFTEN), 0.0, 1.0)


#: shape_repair (issue 14): the corrected collage's luminance is compared with the
#: target's seen at this share of the correction's scale (a sigma: below the prominent
#: tiles, above the photos' texture grain) ...
_REPAIR_SIGMA = 0.25
#: ... and where it still misses by more than this luminance ...
_REPAIR_FLOOR = 0.06
#: ... the correction is remade, fully from this much more on (the weight's ramp) ...
_REPAIR_RAMP = 0.1
#: ... at this share of the scale, with the whole new base and none of the photos' contrast.
_REPAIR_SCALE = 0.5


def repair_weight(target: np.ndarray, corrected: np.ndarray, *, scale: float) -> np.ndarray:
    """Per pixel, the share of the correction to remake finer where the corrected collage
    still misses the target's shapes (issue 14, not in the thesis), an (M, N) float32 map:
    ``w = G_s(clip((|G_s(Y(T) - Y(P))| - a) / b, 0, 1))`` with ``s = scale / 4``,
    ``a`` = :data:`_REPAIR_FLOOR` and ``b`` = :data:`_REPAIR_RAMP`.

    The thesis's new base (eq 6.6) follows the target only at the prominent tiles'
    scale and keeps a third of the collage's base (7.2.14); a shape of the target
    between that scale and the photos' grain (a penguin's flipper, a dark window, an
    eye) that no tile draws stays missing in ``P``. Seen at ``s`` the photos' texture
    cancels, so ``w`` is 0 wherever the corrected collage already reads as the target
    there and rises only where a person would see the target's shape missing (the 7 dev
    collages at ``balanced``: mean weight 0.9-8.6%, above 0.5 on at most 1.4% of the
    area)."""
    target_rgb, corrected_rgb = check_float_rgb_pair(target, corrected, ("target", "corrected"))
    check_positive(scale, "scale")
    sigma = max(1.0, _REPAIR_SIGMA * scale)
    miss = cv2.GaussianBlur(luminance(target_rgb) - luminance(corrected_rgb), (0, 0), sigma)
    ramp = np.clip((np.abs(miss) - np.float32(_REPAIR_FLOOR)) * np.float32(1.0 / _REPAIR_RAMP),
                   0.0, 1.0)
    return np.clip(cv2.GaussianBlur(ramp, (0, 0), sigma), 0.0, 1.0).astype(np.float32)


def _repair_job(scale: float, settings: dict) -> tuple[float, dict]:
    """The finer correction of the shape repair: at ``scale`` * :data:`_REPAIR_SCALE`
    with ``base_blend`` 1 and no kept contrast (the new base of eq 6.6 there, in full)."""
    return scale * _REPAIR_SCALE, settings | {"base_blend": 1.0, "keep_contrast": 0.0,
                                              "fill_structure": 0.0}


def _repaired(collage: np.ndarray, target: np.ndarray, change: np.ndarray,
              finer: np.ndarray, scale: float, amount: float) -> np.ndarray:
    """``change`` blended, by ``amount`` times :func:`repair_weight`, with ``finer``, the
    correction of :func:`_repair_job`: where the target's shape is missing, the new base
    at that finer scale, in full (the photos' texture ``C_D`` still passes through)."""
    weight = repair_weight(target, np.clip(collage + change, 0.0, 1.0), scale=scale)
    if not weight.any():
        return change
    return change + (np.float32(amount) * weight)[..., None] * (finer - change)


def postprocess(
    collage: np.ndarray,
    target: np.ndarray,
    *,
    scale: float,
    strength: float = 1.0,
    base_blend: float = 2.0 / 3.0,
    detail_amount: float = 1.0,
    detail_radius: float | None = None,
    range_sigma: float = _DEFAULT_RANGE_SIGMA,
    keep_contrast: float = 0.0,
    fill_structure: float = 0.0,
    fine_weight: np.ndarray | None = None,
    shape_repair: float = 0.0,
) -> np.ndarray:
    """Colour-correct a collage towards its target, ``P_final = P_B' + C_D + P_0`` (eq 6.9).

    ``C_B = TextureSimplify(C)`` (eq 6.12-6.13), ``C_D = C - C_B`` (eq 6.1),
    ``P_B = B_cross(T, C_B)`` (eq 6.6) blended with the old base,
    ``P_B' = base_blend P_B + (1 - base_blend) C_B`` (thesis 7.2.14, against
    gradient reversals), and ``P_0 = detail_amount tau(C) [B_cross(T, C) - G_r(T)]``
    (eq 6.8); the result is ``C + strength (P_final - C)``, clipped to [0, 1]. Issue 14
    adds, not in the thesis: ``keep_contrast = k`` keeps a share of the photos' own
    shapes, ``P_B + k (C_B - G(C_B))`` with ``G`` a Gaussian of sigma ``scale / 2``
    (where the target is flat under a tile the thesis's blend leaves a third of the
    photo's object contrast, a smear; ``k = 0.5`` leaves two thirds);
    ``fill_structure = f`` adds the target's strong sub-tile shapes the result lacks
    (:func:`structure_fill`); ``fine_weight = w`` (:func:`fine_weight`) makes the change
    ``(1 - w) D(scale) + w D(scale / FINE_RATIO)``, small tiles at their own scale;
    ``shape_repair = r`` then remakes a share ``r w'`` of it at half the scale with the
    whole new base, ``w'`` = :func:`repair_weight` (where the target's shapes are
    still missing).
    Every detail of the result comes from the collage's photos: the target
    enters only smoothed at tile scale across the photos' objects (``P_B``) and
    bent into the photos' own texture (``P_0``), never as an overlay.

    Parameters
    ----------
    collage : (M, N, 3) ndarray
        The uncorrected collage ``C``, RGB float in [0, 1].
    target : (M, N, 3) ndarray
        The target ``T``, same shape.
    scale : float
        Radius in pixels of the base/detail split and of the new base, > 0: on
        the order of the most prominent tiles (thesis 6.3, within a factor of
        2), e.g. the median tile's equivalent radius ``sqrt(area / pi)``.
    strength : float
        In [0, 1]: 0 returns a bit-identical copy of ``collage``, 1 the full
        correction ``P_final``.
    base_blend : float
        In [0, 1]: weight of the new base against the collage's own.
    detail_amount : float
        Multiplier of the detail enhancement ``P_0``, >= 0 (0 turns it off).
    detail_radius : float, optional
        Radius ``r`` of the detail enhancement, > 0; default
        ``clip(scale / 16, 2, 4)`` pixels.
    range_sigma : float
        Edge sensitivity of every cross filter in YIQ units, > 0.
    keep_contrast : float
        In [0, 1]: share of the photos' object contrast the new base keeps.
    fill_structure : float
        In [0, 1]: weight of :func:`structure_fill` (0 off, the thesis's correction).
    fine_weight : (M, N) ndarray, optional
        In [0, 1] per pixel: the share of the correction made at ``scale / FINE_RATIO``
        (default: none, one scale as in the thesis).
    shape_repair : float
        In [0, 1]: weight of the finer correction where :func:`repair_weight` finds the
        target's shapes missing (0 off, the thesis's correction).

    Returns
    -------
    (M, N, 3) ndarray
        Of the collage's float dtype, in [0, 1]. Computed in float32.
    """
    collage_rgb, target_rgb = check_float_rgb_pair(collage, target, ("collage", "target"))
    check_unit(strength, "strength")
    settings = {"base_blend": base_blend, "detail_amount": detail_amount,
                "detail_radius": detail_radius, "range_sigma": range_sigma,
                "keep_contrast": keep_contrast, "fill_structure": fill_structure}
    validate_settings(scale=scale, **settings)
    check_unit(shape_repair, "shape_repair")
    if fine_weight is not None:
        fine_weight = _checked_fine_weight(fine_weight, collage_rgb.shape[:2])
    if strength == 0:
        return collage.copy()
    fine = fine_weight is not None and bool(fine_weight.max() > 0)
    jobs = [(scale, settings)] + ([(scale / FINE_RATIO, settings)] if fine else [])
    if shape_repair > 0:
        jobs.append(_repair_job(scale, settings))
    changes = _changes(collage_rgb, target_rgb, jobs)
    change = changes[0]
    if fine:
        change += fine_weight[..., None] * (changes[1] - change)
    if shape_repair > 0:
        change = _repaired(collage_rgb, target_rgb, change, changes[-1], scale, shape_repair)
    result = collage + collage.dtype.type(strength) * change.astype(collage.dtype)
    return np.clip(result, 0.0, 1.0)


def validate_settings(*, scale: float, base_blend: float, detail_amount: float,
                      detail_radius: float | None, range_sigma: float, keep_contrast: float,
                      fill_structure: float) -> None:
    """Raise ``ValueError`` naming the first of :func:`postprocess`'s settings out of range."""
    check_positive(scale, "scale")
    check_unit(base_blend, "base_blend")
    check_non_negative(detail_amount, "detail_amount")
    if detail_radius is not None:
        check_positive(detail_radius, "detail_radius")
    check_positive(range_sigma, "range_sigma")
    check_unit(keep_contrast, "keep_contrast")
    check_unit(fill_structure, "fill_structure")


#: Up to this many pixels (a 1,400 px square) the corrections a collage needs at several
#: scales (``fine_weight``, ``shape_repair``) are made at once on threads (OpenCV's filters
#: release the GIL; issue 15); above it one after the other, so that only one
#: correction's working maps are held at a time (memory first at large sizes).
_CONCURRENT_PIXELS = _BAND_PIXELS


def _changes(collage: np.ndarray, target: np.ndarray,
             jobs: Sequence[tuple[float, dict]]) -> list[np.ndarray]:
    """:func:`_correction_change` for each ``(scale, settings)`` of ``jobs``, in order: on
    a thread each up to :data:`_CONCURRENT_PIXELS`, else one after the other. The
    same arrays either way."""
    def one(job: tuple[float, dict]) -> np.ndarray:
        return _correction_change(collage, target, scale=job[0], **job[1])

    if len(jobs) == 1 or collage.shape[0] * collage.shape[1] > _CONCURRENT_PIXELS:
        return [one(job) for job in jobs]
    with ThreadPoolExecutor(max_workers=len(jobs)) as pool:
        return list(pool.map(one, jobs))


def _checked_fine_weight(weight: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """``weight`` as float32 if it is an (H, W) map in [0, 1] of the collage's ``shape``."""
    weight = check_image_2d(weight, "fine_weight", np.float32)
    check_finite_real(weight, "fine_weight")
    if weight.shape != shape or weight.min() < 0 or weight.max() > 1:
        msg = f"fine_weight must be in [0, 1] with shape {shape}, got {weight.shape}"
        raise ValueError(msg)
    return weight


def _correction_change(
    collage: np.ndarray,
    target: np.ndarray,
    *,
    scale: float,
    base_blend: float,
    detail_amount: float,
    detail_radius: float | None,
    range_sigma: float,
    keep_contrast: float,
    fill_structure: float,
) -> np.ndarray:
    """``P_final - C = base_blend (P_B - C_B) + P_0`` (eq 6.9 with ``C = C_B + C_D``, eq 6.1),
    plus the issue-14 terms ``keep_contrast`` and :func:`structure_fill`; the settings are
    :func:`postprocess`'s, checked by :func:`validate_settings`. Returns an (M, N, 3)
    float32 change, unclipped.
    """
    if detail_radius is None:
        detail_radius = float(np.clip(scale / 16.0, 2.0, 4.0))
    collage_base = texture_simplify(collage, radius=scale, range_sigma=range_sigma)
    base = new_base(target, collage_base, radius=scale, range_sigma=range_sigma)
    if keep_contrast > 0:
        shapes = collage_base - cv2.GaussianBlur(collage_base, (0, 0), scale / 2.0)
        base = base + np.float32(keep_contrast) * shapes
    change = np.float32(base_blend) * (base - collage_base)
    if detail_amount > 0:
        change += detail_enhancement(
            target, collage, radius_small=detail_radius,
            amount=detail_amount, range_sigma=range_sigma,
        )
    if fill_structure > 0:
        corrected = np.clip(collage + change, 0.0, 1.0)
        change += structure_fill(target, corrected, scale=scale, amount=fill_structure)
    return change
