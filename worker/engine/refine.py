"""Error accounting and the choice of tiles to refine (thesis 4.5, ALGORITHM.md section 6)."""

from __future__ import annotations

import cv2
import numpy as np

from worker.engine._checks import check_non_negative, check_unit

__all__ = ["PIXEL_SHARE", "STRUCTURE_SHARE", "error_density", "error_map", "select_active",
           "structure_sigma"]

#: Blur of the structure error (:func:`error_map`) in shares of the next level's mean
#: tile radius: shapes about a tile wide stay, texture within a tile cancels.
STRUCTURE_SHARE = 0.25
#: Weight of the thesis's pixel error against the structure error when both are on
#: (:func:`error_map`): pixel errors of texture draw refinement tiles to the speckles of a
#: meadow, the structure error to the shapes a person misses (balanced, dev set, with the
#: keypoint check: 1 -> 0.3 gave +0.07 dB and +0.1% discernible area).
PIXEL_SHARE = 0.3


def structure_sigma(shape: tuple[int, int], n_tiles: int) -> float:
    """Sigma in pixels of the structure error for a level of ``n_tiles`` tiles over an
    image of ``shape``: :data:`STRUCTURE_SHARE` of the radius ``sqrt(area / pi)`` of
    its mean tile."""
    if n_tiles < 1:
        msg = f"n_tiles must be >= 1, got {n_tiles}"
        raise ValueError(msg)
    return STRUCTURE_SHARE * float(np.sqrt(shape[0] * shape[1] / (np.pi * n_tiles)))


def error_map(
    collage_yiq: np.ndarray,
    target_yiq: np.ndarray,
    salience: np.ndarray,
    edge: np.ndarray,
    *,
    w_luminance: float = 1.0,
    w_chroma: float = 0.5,
    structure_sigma: float = 0.0,
) -> np.ndarray:
    """``E_final = p |C - T| * S * F + |G_sigma * (C - T)|`` per pixel, shape (M, N).

    The first term is the thesis's (eq 4.8): ``|C - T|`` is the weighted absolute
    YIQ difference ``w_l |dY| + w_c (|dI| + |dQ|)``; ``S`` is the salience map and
    ``F`` the edge map of the next level, so errors on salient detail count and
    errors on strong step edges (hard to match, easy to over-refine) count less.

    The second (issue 14, not in the thesis; off when ``structure_sigma`` is 0) is
    the same weighted difference of the two images seen at the next level's tile
    scale (Gaussian, ``sigma`` in pixels), undiscounted: a penguin's black flipper
    or a dark branch across a green ground that the collage lost. Pixel errors of
    fine texture (a meadow's speckles against another meadow) cancel under the
    blur and no longer draw every refinement tile, while a shape of the target
    that no tile draws, discounted twice by ``F`` in the thesis's term (its
    outline is a strong edge), now draws them. With the second term on, the first is
    weighted by ``p`` = :data:`PIXEL_SHARE` (1 without it, the thesis's error).
    """
    if collage_yiq.shape != target_yiq.shape or collage_yiq.ndim != 3:
        msg = f"collage {collage_yiq.shape} and target {target_yiq.shape} must be equal (M, N, 3)"
        raise ValueError(msg)
    if salience.shape != collage_yiq.shape[:2] or edge.shape != collage_yiq.shape[:2]:
        msg = "salience and edge maps must have the collage's (M, N) shape"
        raise ValueError(msg)
    check_non_negative(structure_sigma, "structure_sigma")
    signed = (collage_yiq - target_yiq).astype(np.float32)
    error = _weighted(np.abs(signed), w_luminance, w_chroma) * salience * edge
    if structure_sigma > 0:
        error *= np.float32(PIXEL_SHARE)
        seen = cv2.GaussianBlur(signed, (0, 0), structure_sigma)
        error = error + _weighted(np.abs(seen), w_luminance, w_chroma)
    return error.astype(np.float32)


def _weighted(diff: np.ndarray, w_luminance: float, w_chroma: float) -> np.ndarray:
    """``w_l |dY| + w_c (|dI| + |dQ|)`` of an (M, N, 3) absolute difference."""
    return w_luminance * diff[..., 0] + w_chroma * (diff[..., 1] + diff[..., 2])


def error_density(error: np.ndarray, labels: np.ndarray, n_tiles: int) -> np.ndarray:
    """Sum of ``error`` over each tile divided by its area, shape (n_tiles,)."""
    if error.shape != labels.shape:
        msg = f"error {error.shape} and labels {labels.shape} must have the same shape"
        raise ValueError(msg)
    flat = labels.ravel()
    sums = np.bincount(flat, weights=error.ravel(), minlength=n_tiles)[:n_tiles]
    areas = np.bincount(flat, minlength=n_tiles)[:n_tiles]
    return np.divide(sums, areas, out=np.zeros(n_tiles), where=areas > 0)


def select_active(density: np.ndarray, fraction: float, *, tolerance: float = 1e-4) -> np.ndarray:
    """Indices (ascending) of the tiles to refine: the worst ``fraction`` by density.

    Never more than ``floor(fraction * K)`` tiles (chapter 7.2.9's "worst 25%"),
    and only tiles whose density exceeds ``tolerance``: a perfect collage
    activates none. Ties are broken by tile index.
    """
    check_unit(fraction, "fraction")
    density = np.asarray(density, dtype=np.float64)
    count = int(np.floor(fraction * density.size + 1e-9))
    order = np.lexsort((np.arange(density.size), -density))[:count]
    return np.sort(order[density[order] > tolerance])
