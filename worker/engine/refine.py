"""Error accounting and the choice of tiles to refine (thesis 4.5, ALGORITHM.md section 6)."""

from __future__ import annotations

import numpy as np

__all__ = ["error_density", "error_map", "select_active"]


def error_map(
    collage_yiq: np.ndarray,
    target_yiq: np.ndarray,
    salience: np.ndarray,
    edge: np.ndarray,
    *,
    w_luminance: float = 1.0,
    w_chroma: float = 0.5,
) -> np.ndarray:
    """``E_final = |C - T| * S * F`` (eq 4.8), per pixel, shape (M, N).

    ``|C - T|`` is the weighted absolute YIQ difference
    ``w_l |dY| + w_c (|dI| + |dQ|)``; ``S`` is the salience map and ``F`` the edge
    map of the next level, so errors on salient detail count and errors on strong
    step edges (hard to match, easy to over-refine) count less.
    """
    if collage_yiq.shape != target_yiq.shape or collage_yiq.ndim != 3:
        msg = f"collage {collage_yiq.shape} and target {target_yiq.shape} must be equal (M, N, 3)"
        raise ValueError(msg)
    if salience.shape != collage_yiq.shape[:2] or edge.shape != collage_yiq.shape[:2]:
        msg = "salience and edge maps must have the collage's (M, N) shape"
        raise ValueError(msg)
    diff = np.abs(collage_yiq - target_yiq)
    weighted = w_luminance * diff[..., 0] + w_chroma * (diff[..., 1] + diff[..., 2])
    return (weighted * salience * edge).astype(np.float32)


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
    if not 0.0 <= fraction <= 1.0:
        msg = f"fraction must be in [0, 1], got {fraction}"
        raise ValueError(msg)
    density = np.asarray(density, dtype=np.float64)
    count = int(np.floor(fraction * density.size + 1e-9))
    order = np.lexsort((np.arange(density.size), -density))[:count]
    return np.sort(order[density[order] > tolerance])
