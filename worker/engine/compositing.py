"""Feathering and blending of the placed photos into a collage (thesis chapter 5).

After matching, tile ``k`` of a level has a *placed photo*: an RGB float image
``photos[k]`` of shape ``(h_k, w_k, 3)`` whose top-left pixel lands on the collage
pixel ``offsets[k] = (row, col)`` (integers; the photo may stick out of the canvas on
any side, it is clipped). Once :mod:`worker.engine.seams` has built the edge-weight map
``e_final`` (eq 5.1-5.3 / 7.8-7.10) and the path-cost regions, this module feathers
each region's mask with a radius that shrinks where the edge weight is strong
(:func:`feather_weights`, the adaptive Gaussian blur of thesis 5.2.1) and blends the
photos (:func:`composite`; ALGORITHM.md section 5).

Coordinates are ``(row, col)``; boxes are ``(r0, c0, r1, c1)`` with exclusive ends.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import cv2
import numpy as np
from scipy import ndimage

from worker.engine._checks import (
    check_finite_real,
    check_labels,
    check_map,
    check_placements,
    check_radii,
    clip_box,
)
from worker.engine.features import gaussian_blur

__all__ = [
    "TileWeight",
    "composite",
    "feather_weights",
]

#: Strength a disagreement raises the seam to at most: a feather of about 2 px at the
#: default radii, so the crisp seam still smooths the path-cost labels' steps (they are
#: found at reduced resolution) instead of showing them as jagged pixel stairs.
CRISP_MAX = 0.6

# Default feather radii (pixels), smallest used on strong edges, largest in smooth areas.
DEFAULT_RADII: tuple[float, ...] = (1.0, 4.0, 12.0)


class TileWeight(NamedTuple):
    """Feather weight of one tile, stored only inside its (grown) bounding box.

    Attributes
    ----------
    bbox : tuple of int
        ``(r0, c0, r1, c1)`` of the window in the collage, exclusive ends (empty for a
        tile without pixels).
    weights : (r1 - r0, c1 - c0) float32 ndarray
        The tile's blending weight at each window pixel, in [0, 1].
    """

    bbox: tuple[int, int, int, int]
    weights: np.ndarray


# --------------------------------------------------------------------------- validation


# --------------------------------------------------------------------------- feathering


def _radius_position(strength: np.ndarray, radii: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per pixel, the bracketing radius index and interpolation fraction for ``strength``.

    The wanted radius is geometric in strength: ``r(s) = r_max (r_min / r_max)^s``, so
    ``s = 1`` gives the smallest radius and ``s = 0`` the largest; it is located among
    the given radii by its logarithm.
    """
    if radii.size == 1:
        zeros = np.zeros(strength.shape, dtype=np.float32)
        return zeros.astype(np.int64), zeros
    logs = np.log(radii)
    wanted = logs[-1] + np.clip(strength, 0.0, 1.0) * (logs[0] - logs[-1])
    position = np.interp(wanted, logs, np.arange(radii.size, dtype=np.float64))
    lower = np.minimum(np.floor(position).astype(np.int64), radii.size - 2)
    return lower, (position - lower).astype(np.float32)


def feather_weights(
    labels: np.ndarray,
    strength: np.ndarray,
    *,
    radii: Sequence[float] = DEFAULT_RADII,
    spread: float | None = None,
    n_labels: int | None = None,
) -> list[TileWeight]:
    """Adaptive feathering of the tile masks: crisp along edges, soft elsewhere (thesis 5.2.1).

    Each binary tile mask is blurred with ``G_r`` for every ``r`` in ``radii``; per pixel
    the blur of radius ``r(s) = r_max (r_min / r_max)^s`` is interpolated (linearly in
    ``log r``) from the two nearest radii, ``s`` being the edge strength there: strong
    edges get the smallest radius (crisp transitions along object edges), smooth regions
    the largest (soft transitions), as in the thesis's "adaptive Gaussian blur" of the
    region masks. The work is done inside each tile's bounding box grown by the reach of
    the largest blur (``2 r_max``), never full frame per tile. The weights of all tiles
    are finally divided by their sum, so they add up to 1 at every labelled pixel.

    The strength is first spread with a max filter and a blur of radius ``spread``: a
    seam lying on an edge is then crisp over the whole width of the transition, not only
    on the edge's one- to three-pixel ridge (which would let the wide blur bleed through
    next to it).

    The steps: :func:`_spread_strength`, :func:`_radius_position`, :func:`_tile_feather`
    per tile, :func:`_normalise`.

    Parameters
    ----------
    labels : (H, W) int ndarray
        Tile index per pixel; negative values belong to no tile.
    strength : (H, W) ndarray
        Edge strength in [0, 1] (``e_final``); values outside are clipped.
    radii : sequence of float
        Feather radii ``> 0`` (``sigma = r / 2``). The defaults (1, 4, 12) go from a
        nearly hard cut on edges to a soft blend about 25 pixels wide.
    spread : float, optional
        Radius of the strength spreading; default ``r_max / 2``; 0 disables it.
    n_labels : int, optional
        Number of tiles ``K``; default ``labels.max() + 1``.

    Returns
    -------
    list of TileWeight
        ``K`` entries, entry ``k`` the weight of tile ``k`` in its window (empty window for
        a tile without pixels).
    """
    labels = check_labels(labels)
    strength = _check_strength(strength, labels.shape, of="labels")
    radii_array = check_radii(radii)
    spread = float(radii_array[-1]) / 2.0 if spread is None else spread
    if not spread >= 0:
        msg = f"spread must be >= 0, got {spread}"
        raise ValueError(msg)
    top = int(labels.max())
    if n_labels is None:
        n_labels = max(top + 1, 0)
    elif isinstance(n_labels, bool) or int(n_labels) != n_labels or n_labels < top + 1:
        msg = f"n_labels must be an integer >= labels.max() + 1 = {top + 1}, got {n_labels!r}"
        raise ValueError(msg)

    lower, fraction = _radius_position(_spread_strength(strength, spread), radii_array)
    reach = int(math.ceil(2.0 * float(radii_array[-1]))) + 1
    raw = [_tile_feather(labels, k, box, radii_array, (lower, fraction), reach)
           for k, box in enumerate(_tile_slices(labels, int(n_labels)))]
    return _normalise(raw, labels.shape)


def _spread_strength(strength: np.ndarray, spread: float) -> np.ndarray:
    """The edge strength ``e_final`` (eq 5.2) clipped to [0, 1] and spread by a max filter
    and a blur ``G_spread``, so that the crisp feather of thesis 5.2.1 covers the whole
    transition across an edge, not only its ridge (0 disables the spreading)."""
    level = np.clip(strength.astype(np.float32), 0.0, 1.0)
    if spread > 0:
        size = 2 * int(math.ceil(spread)) + 1
        level = cv2.dilate(level, np.ones((size, size), dtype=np.uint8))
        level = gaussian_blur(level, spread)
    return level


def _tile_feather(
    labels: np.ndarray,
    k: int,
    box: tuple[int, int, int, int] | None,
    radii: np.ndarray,
    position: tuple[np.ndarray, np.ndarray],
    reach: int,
) -> TileWeight:
    """Unnormalised weight of tile ``k``: its binary mask under the adaptive Gaussian blur
    of thesis 5.2.1 (the blur radius shrinks with ``e_final``, eq 5.2), in the tile's
    bounding ``box`` grown by ``reach``.

    Per pixel the mask blurred with the radii just below and above the wanted one
    (``position``: :func:`_radius_position`'s index and fraction) is interpolated,
    ``below + fraction (above - below)``; the blurs are selected with ``np.where``
    rather than gathered from a stack.
    """
    if box is None:
        return TileWeight((0, 0, 0, 0), np.zeros((0, 0), dtype=np.float32))
    r0, c0, r1, c1 = clip_box(
        (box[0] - reach, box[1] - reach, box[2] + reach, box[3] + reach), labels.shape
    )
    tile = (labels[r0:r1, c0:c1] == k).astype(np.float32)
    blurred = [gaussian_blur(tile, float(r)) for r in radii]
    if radii.size == 1:
        weight = blurred[0]
    else:
        low = position[0][r0:r1, c0:c1]
        below, above = blurred[-2], blurred[-1]
        for index in range(radii.size - 3, -1, -1):
            selected = low == index
            below = np.where(selected, blurred[index], below)
            above = np.where(selected, blurred[index + 1], above)
        weight = below + position[1][r0:r1, c0:c1] * (above - below)
    return TileWeight((r0, c0, r1, c1), np.clip(weight, 0.0, 1.0, out=weight))


def _normalise(raw: Sequence[TileWeight], shape: tuple[int, ...]) -> list[TileWeight]:
    """The tiles' weights divided by their sum at every pixel (0 where it is 0), so that
    the feathered masks of thesis 5.2.1 partition each labelled pixel."""
    total = np.zeros(shape[:2], dtype=np.float32)
    for (r0, c0, r1, c1), weight in raw:
        if weight.size:
            total[r0:r1, c0:c1] += weight
    out: list[TileWeight] = []
    for bbox, weight in raw:
        r0, c0, r1, c1 = bbox
        if weight.size:
            window = total[r0:r1, c0:c1]
            weight = np.divide(weight, window, out=np.zeros_like(weight), where=window > 0)
        out.append(TileWeight(bbox, weight))
    return out


def _tile_slices(labels: np.ndarray, n_labels: int) -> list[tuple[int, int, int, int] | None]:
    """Bounding box ``(r0, c0, r1, c1)`` of each label ``0..n_labels-1`` (None if absent)."""
    shifted = np.where(labels >= 0, labels + 1, 0)
    found = ndimage.find_objects(shifted, max_label=n_labels)
    return [
        None if s is None else (s[0].start, s[1].start, s[0].stop, s[1].stop) for s in found
    ]


# --------------------------------------------------------------------------- compositing


def composite(
    canvas: np.ndarray,
    photos: Sequence[np.ndarray],
    offsets: np.ndarray,
    labels: np.ndarray,
    strength: np.ndarray,
    *,
    radii: Sequence[float] = DEFAULT_RADII,
    mask: np.ndarray | None = None,
    spread: float | None = None,
    disagreement: float | None = None,
) -> np.ndarray:
    """Blend the placed photos into the collage with adaptive feathering (thesis 5.2.1).

    Tile ``k`` (pixels with ``labels == k``) shows ``photos[k]`` placed at ``offsets[k]``,
    blended across the seams with the weights of :func:`feather_weights`. Pixels outside
    every tile (``labels < 0``, or ``mask`` False) keep the ``canvas``: for a refinement
    pass the canvas is the previous collage and it takes part in the feathering as one
    more tile, so the new tiles blend into it with the same adaptive seam (which reaches
    up to about ``2 r`` pixels outside the mask; pixels farther away are copied
    unchanged, bit for bit). Where a photo does not cover a pixel its weight is dropped
    and the others are renormalised (the canvas if no photo remains).

    The steps: :func:`_tiles_with_canvas`, :func:`feather_weights`, :func:`_layers`,
    :func:`_accumulate`, with ``disagreement`` :func:`_crisp_strength` and a second
    feathering, then the normalised blend.

    Parameters
    ----------
    canvas : (H, W, 3) ndarray
        The collage so far (for the first level anything, e.g. zeros; it only shows where
        no photo covers). Not modified.
    photos : sequence of (h_k, w_k, 3) ndarray
        The placed RGB photo of each tile ``k = 0..K-1``.
    offsets : (K, 2) int ndarray
        Collage ``(row, col)`` of each photo's top-left pixel; may be negative.
    labels : (H, W) int ndarray
        Tile per pixel in ``[-1, K)`` (:func:`~worker.engine.seams.path_cost_labels`).
    strength : (H, W) ndarray
        Edge strength in [0, 1] driving the feather radius (``e_final``).
    radii : sequence of float
        Feather radii, see :func:`feather_weights`.
    mask : (H, W) bool ndarray, optional
        Region to re-composite; None means every labelled pixel.
    spread : float, optional
        Strength spreading radius, see :func:`feather_weights`.
    disagreement : float, optional
        Feather only where neighbours agree (issue 14: a wide blend of mismatched
        photos is a double exposure): where the photos blended at a pixel differ
        by a standard deviation ``sd`` of grey, the edge strength is raised to
        ``CRISP_MAX * clip(sd / disagreement - 0.5, 0, 1)`` and the blend recomputed, so the
        seam is crisp there (photos closer than half of it keep the soft blend).
        None or 0: the thesis's feathering only.

    Returns
    -------
    (H, W, 3) float32 ndarray
        The new collage.
    """
    canvas, photos, offsets, labels, strength, mask = _check_inputs(
        canvas, photos, offsets, labels, strength, mask, radii, spread)
    shape = (int(canvas.shape[0]), int(canvas.shape[1]))
    out = canvas.astype(np.float32, copy=True)
    tiles, uses_canvas = _tiles_with_canvas(labels, mask, len(photos))
    if tiles is None:
        return out
    n_labels = len(photos) + int(uses_canvas)
    weights = feather_weights(tiles, strength, radii=radii, spread=spread, n_labels=n_labels)
    layers = _layers(out, photos, offsets, weights, uses_canvas)
    accum, wsum, square, touched = _accumulate(shape, layers, weights)
    if disagreement is not None and disagreement > 0:
        # Where the blended photos disagree, a wide feather is a double exposure:
        # make the seam crisp there as if it ran along an edge, and blend again.
        crisp = _crisp_strength(accum, wsum, square, strength, disagreement)
        weights = feather_weights(tiles, crisp, radii=radii, spread=spread, n_labels=n_labels)
        accum, wsum, _, touched = _accumulate(shape, layers, weights, second_moment=False)
    # Only pixels some photo contributes to change; everything else is the canvas, exactly.
    np.divide(accum, wsum[..., None], out=out, where=touched[..., None])
    return out


def _check_inputs(canvas: np.ndarray, photos: Sequence[np.ndarray], offsets: np.ndarray,
                  labels: np.ndarray, strength: np.ndarray, mask: np.ndarray | None,
                  radii: Sequence[float], spread: float | None) -> tuple:
    """:func:`composite`'s arguments checked (ValueError before any work): the maps
    against the canvas's shape, the labels against the number of photos, the radii and
    the spread; returns ``(canvas, photos, offsets, labels, strength, mask)``."""
    canvas = np.asarray(canvas)
    if canvas.ndim != 3 or canvas.shape[2] != 3 or canvas.shape[0] == 0 or canvas.shape[1] == 0:
        msg = f"canvas must be a non-empty (H, W, 3) RGB image, got shape {canvas.shape}"
        raise ValueError(msg)
    photos, offsets = check_placements(photos, offsets)
    shape = (int(canvas.shape[0]), int(canvas.shape[1]))
    labels = check_labels(labels, shape=shape, of="canvas")
    if int(labels.max()) >= len(photos):
        msg = f"labels must be < the number of photos ({len(photos)}), got {int(labels.max())}"
        raise ValueError(msg)
    strength = _check_strength(strength, shape, of="canvas")
    if mask is not None:
        mask = check_map(mask, "mask", shape, of="canvas")
    check_radii(radii)
    if spread is not None and not spread >= 0:
        msg = f"spread must be >= 0, got {spread}"
        raise ValueError(msg)
    return canvas, photos, offsets, labels, strength, mask


def _check_strength(strength: np.ndarray, shape: tuple[int, int], *, of: str) -> np.ndarray:
    """The edge strength ``e_final`` (eq 5.2) as a finite real ``(H, W)`` map of ``shape``."""
    strength = check_map(strength, "strength", shape, of=of)
    check_finite_real(strength, "strength")
    return strength


def _tiles_with_canvas(labels: np.ndarray, mask: np.ndarray | None, n_tiles: int
                       ) -> tuple[np.ndarray | None, bool]:
    """The labels to feather (thesis 5.2.1) with the pixels kept from the canvas (off
    ``mask`` or unlabelled) as one more tile, ``n_tiles``, and whether there are any;
    None when no pixel is to be composited."""
    tiles = labels.astype(np.int64, copy=True)
    if mask is not None:
        tiles[~mask.astype(bool)] = -1
    keep_canvas = tiles < 0
    if keep_canvas.all():
        return None, False
    uses_canvas = bool(keep_canvas.any())
    if uses_canvas:
        tiles[keep_canvas] = n_tiles
    return tiles, uses_canvas


def _crisp_strength(accum: np.ndarray, wsum: np.ndarray, square: np.ndarray,
                    strength: np.ndarray, disagreement: float) -> np.ndarray:
    """``max(clip(e_final, 0, 1), CRISP_MAX clip(sd / disagreement - 0.5, 0, 1))``: the edge
    strength of eq 5.2 raised where the photos blended at a pixel disagree (issue 14), ``sd``
    the weighted standard deviation of their grey from :func:`_accumulate`'s moments."""
    mean = accum / np.maximum(wsum, 1e-6)[..., None]
    grey = (mean[..., 0] + mean[..., 1] + mean[..., 2]) / 3
    spread_y = np.sqrt(np.maximum(square / np.maximum(wsum, 1e-6) - grey ** 2, 0.0))
    crisp = np.clip(spread_y / np.float32(disagreement) - 0.5, 0.0, 1.0) * CRISP_MAX
    return np.maximum(np.clip(strength, 0.0, 1.0), crisp)


class _Layer(NamedTuple):
    """The part of one photo (or of the canvas) that its feather window covers:
    ``box`` ``(i0, j0, i1, j1)`` in the collage, its RGB ``pixels`` (float32, a view
    where the photo is float32), their ``grey`` (channel mean) and whether it is a photo."""

    index: int
    box: tuple[int, int, int, int]
    pixels: np.ndarray
    grey: np.ndarray
    is_photo: bool


def _layers(canvas: np.ndarray, photos: Sequence[np.ndarray], offsets: np.ndarray,
            weights: Sequence[TileWeight], uses_canvas: bool) -> list[_Layer]:
    """Each photo's pixels within its feather window (and the canvas's as the last
    layer when ``uses_canvas``), cut once for both blends of :func:`composite` (the
    windows depend on the labels only, not on the strength)."""
    shape = canvas.shape[:2]
    sources = [(photos[k], offsets[k], True) for k in range(len(photos))]
    if uses_canvas:
        sources.append((canvas, (0, 0), False))
    layers = []
    for index, (pixels_k, (off_r, off_c), is_photo) in enumerate(sources):
        bbox, weight = weights[index]
        if weight.size == 0:
            continue
        height, width = pixels_k.shape[:2]
        r0, c0, r1, c1 = bbox
        i0, j0, i1, j1 = clip_box((off_r, off_c, off_r + height, off_c + width), shape)
        i0, j0, i1, j1 = max(i0, r0), max(j0, c0), min(i1, r1), min(j1, c1)
        if i0 >= i1 or j0 >= j1:
            continue
        pixels = np.asarray(pixels_k[i0 - off_r : i1 - off_r, j0 - off_c : j1 - off_c],
                            dtype=np.float32)
        grey = (pixels[..., 0] + pixels[..., 1] + pixels[..., 2]) / 3
        layers.append(_Layer(index, (i0, j0, i1, j1), pixels, grey, is_photo))
    return layers


def _accumulate(shape: tuple[int, int], layers: Sequence[_Layer],
                weights: Sequence[TileWeight], *, second_moment: bool = True
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``sum_k w_k p_k`` (H, W, 3), ``sum_k w_k`` and ``sum_k w_k mean(p_k)^2`` (H, W) of
    the weighted layers (the third, the second moment of grey for the disagreement, only
    with ``second_moment``; zeros otherwise), and the (H, W) bool mask of the pixels some
    photo reaches: the numerator and denominator of the blend of thesis 5.2.1."""
    accum = np.zeros((*shape, 3), dtype=np.float32)
    wsum = np.zeros(shape, dtype=np.float32)
    square = np.zeros(shape, dtype=np.float32)
    touched = np.zeros(shape, dtype=bool)
    for layer in layers:
        (r0, c0, _, _), weight = weights[layer.index]
        i0, j0, i1, j1 = layer.box
        w = weight[i0 - r0 : i1 - r0, j0 - c0 : j1 - c0]
        accum[i0:i1, j0:j1] += w[..., None] * layer.pixels
        wsum[i0:i1, j0:j1] += w
        if second_moment:
            square[i0:i1, j0:j1] += w * layer.grey * layer.grey
        if layer.is_photo:
            touched[i0:i1, j0:j1] |= w > 0
    return accum, wsum, square, touched
