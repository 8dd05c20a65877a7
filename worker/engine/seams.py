"""Seam costs of a collage: the edge-weight map and path-cost regions (thesis chapter 5).

After matching, tile ``k`` of a level has a *placed photo*: an RGB float image
``photos[k]`` of shape ``(h_k, w_k, 3)`` whose top-left pixel lands on the collage
pixel ``offsets[k] = (row, col)`` (integers; the photo may stick out of the canvas on
any side, it is clipped). Before blending (:mod:`worker.engine.compositing`) this module

1. builds an edge-weight map from the placed photos (eq 5.1-5.3 / 7.8-7.10):
   :func:`edge_weight` per photo, :func:`boundary_proximity` around the original
   Voronoi boundaries, :func:`combined_edge_weight` for their maximum;
2. re-partitions the collage from the tile sites with path cost instead of
   Euclidean distance (:func:`path_cost_labels`, thesis 5.2.1), so that region
   boundaries run along the photos' object edges (ALGORITHM.md section 5).

Coordinates are ``(row, col)``; boxes are ``(r0, c0, r1, c1)`` with exclusive ends.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from concurrent.futures import Future, ThreadPoolExecutor

import cv2
import numpy as np
from scipy.sparse import csr_array
from scipy.sparse.csgraph import dijkstra

from worker.engine._checks import (
    check_count,
    check_finite_real,
    check_image_2d,
    check_labels,
    check_map,
    check_non_negative,
    check_placements,
    check_regions,
    check_shape,
    clip_box,
)
from worker.engine.color import luminance
from worker.engine.features import corner_map, gaussian_blur, gradient_magnitude

__all__ = [
    "boundary_proximity",
    "combined_edge_weight",
    "edge_weight",
    "path_cost_labels",
    "photo_bboxes",
]

# Most folds of the corner map per scale in the edge weights (see edge_weight).
DEFAULT_CORNER_ITERATIONS = 3
#: Photos whose edge weights :func:`combined_edge_weight` computes at once (issue 15:
#: the compositing's largest single-process step; a core each on this 2-core machine).
EDGE_THREADS = 2


def photo_bboxes(photos: Sequence[np.ndarray], offsets: np.ndarray) -> np.ndarray:
    """The rectangle each placed photo covers, ``(K, 4)`` int64 ``(r0, c0, r1, c1)``.

    Not clipped to any canvas; usable as ``allowed`` in :func:`path_cost_labels`.

    Parameters
    ----------
    photos : sequence of (h_k, w_k, 3) ndarray
        The placed photos.
    offsets : (K, 2) int ndarray
        Collage ``(row, col)`` of each photo's top-left pixel.
    """
    photos, offsets = check_placements(photos, offsets)
    sizes = np.array([p.shape[:2] for p in photos], dtype=np.int64).reshape(-1, 2)
    return np.concatenate([offsets, offsets + sizes], axis=1)


# --------------------------------------------------------------------------- edge weights


def _scale_context(level: int, corner_radius: int) -> int:
    """Pixels of context scale ``level`` of :func:`edge_weight` reads around a pixel.

    The blur (``2 sigma = 2^level``), the gradient and one median window
    (``corner_radius 2^level``), plus two; further iterations of the corner map reach
    farther in principle, but what they add there is far below the quantisation step.
    """
    size = 2**level
    return (2 + corner_radius) * size + 2


def _shrink(image: np.ndarray, factor: int) -> np.ndarray:
    """Means over ``factor x factor`` blocks (``cv2.INTER_AREA``, integer factor), the
    image first extended by reflection below and right to whole blocks."""
    height, width = image.shape
    rows, cols = -(-height // factor), -(-width // factor)
    padded = cv2.copyMakeBorder(image, 0, rows * factor - height, 0, cols * factor - width,
                                cv2.BORDER_REFLECT)
    return cv2.resize(padded, (cols, rows), interpolation=cv2.INTER_AREA)


def _scale_edges(window: np.ndarray, level: int, corner_radius: int, iterations: int) -> np.ndarray:
    """``Corner(xi_{2^i}, corner_radius 2^i)`` of one scale ``i`` of eq 5.1, in [0, 1].

    Scale 0 is the corner map of ``xi_1`` at full resolution. For ``i >= 1`` the
    gradient magnitude ``xi = xi_{2^i}`` is computed at full resolution (a blur and two
    Sobel filters: cheap, and exact) but the corner map, whose iterated medians are the
    expensive part, on ``xi`` averaged over ``f x f`` blocks, ``f = 2^i``
    (:func:`_shrink`), with the finest median radius ``corner_radius``, i.e.
    ``corner_radius 2^i`` pixels: ``4^i`` times fewer pixels and ``2^i`` times narrower
    windows. What it yields is transferred as the share of ``xi`` that survives the
    folding, ``rho = Corner(xi_f) / xi_f`` in [0, 1] (about 1 on an object edge's ridge,
    about 0 over a texture), enlarged bilinearly and applied to the full-resolution
    ``xi``: ``rho * xi``. So edges keep their full-resolution position, profile and
    height, which the coarse grid cannot hold (a 4-pixel block halves the ridge of a
    scale-2 step edge, 0.88 -> 0.55 at worst), while textures are folded away as at full
    resolution. Blocks start at multiples of ``f`` in ``window``'s frame. On placed photos
    this correlates with the full-resolution corner map at 0.9-0.99 per scale (mean 0.95;
    0.77-0.90 when the coarse corner map itself is enlarged); what the coarse grid loses
    is part of a ridge's flanks when the edge lies on a block boundary (the flank block
    is then the local median): there the weight of :func:`edge_weight` across a step edge
    is 85-95% of the full-resolution one, 99% when the edge lies inside a block.
    """
    xi = gradient_magnitude(window, float(2**level))
    if level == 0:
        return np.clip(corner_map(xi, corner_radius, max_iterations=iterations), 0.0, 1.0)
    factor = 2**level
    coarse = _shrink(xi, factor)
    folded = np.clip(corner_map(coarse, corner_radius, max_iterations=iterations), 0.0, 1.0)
    survival = np.clip(folded / np.maximum(coarse, np.float32(1e-6)), 0.0, 1.0)
    height, width = window.shape
    size = (survival.shape[1] * factor, survival.shape[0] * factor)
    survival = cv2.resize(survival, size, interpolation=cv2.INTER_LINEAR)[:height, :width]
    return xi * survival


def _edge_weight_box(
    luma: np.ndarray,
    box: tuple[int, int, int, int],
    scales: int,
    corner_radius: int,
    iterations: int,
) -> np.ndarray:
    """:func:`edge_weight` of ``luma`` (float32) at the pixels of ``box`` (in ``luma``'s
    frame), each scale computed only on ``box`` grown by its own context.

    The window of scale ``i`` starts on a multiple of ``2^i``, so its blocks are those of
    ``luma`` as a whole: cropping ``luma`` at multiples of ``2^(scales - 1)`` changes
    nothing but the context at the crop's edges.
    """
    r0, c0, r1, c1 = box
    height, width = luma.shape
    total = np.zeros((r1 - r0, c1 - c0), dtype=np.float32)
    for level in range(scales):
        context = _scale_context(level, corner_radius)
        size = 2**level
        a0, b0 = max(r0 - context, 0) // size * size, max(c0 - context, 0) // size * size
        a1, b1 = min(r1 + context, height), min(c1 + context, width)
        edges = _scale_edges(luma[a0:a1, b0:b1], level, corner_radius, iterations)
        total += edges[r0 - a0 : r1 - a0, c0 - b0 : c1 - b0]
    total *= np.float32(1.0 / scales)
    return total


def edge_weight(
    luma: np.ndarray,
    *,
    scales: int = 3,
    corner_radius: int = 3,
    corner_iterations: int = DEFAULT_CORNER_ITERATIONS,
) -> np.ndarray:
    """Edge contribution ``e(I)`` of one photo to the seam cost (eq 5.1 / 7.8).

    ``e(I) = sum_{i=0..M} |grad(G_{2^i} * I)|`` over ``M + 1 = scales`` scales, with
    the texture edges removed by the corner map (thesis 5.2.1, chapter 3): each
    scale-normalised gradient magnitude ``xi_{2^i}`` (as :func:`features.gradient_magnitude`)
    is replaced by ``Corner(xi_{2^i}, corner_radius * 2^i)``. The corner map folds
    away stationary textures (where the gradient magnitude is a texture itself) and keeps
    the thin ridges of object edges; its median window grows with the scale so that the
    ridge of a coarse edge, about ``2^i`` pixels wide, stays thinner than the window.
    The sum is divided by ``scales``, so a unit step edge scores about 0.7 and the map
    lies in [0, 1].

    The corner map of scale ``i`` is computed on the gradient magnitude averaged over
    ``2^i x 2^i`` blocks, with the finest median window, and brought back to full
    resolution as the share of the gradient magnitude it keeps (:func:`_scale_edges`): the
    same operator up to resampling, ``4^i`` times cheaper. The corner map is folded at most
    ``corner_iterations`` times. Eq 3.6 iterates until the local median is ~0, but on
    placed photos the 1%-of-pixels stopping rule is almost never met within 8 folds (7.95
    on average), and the folds after the third change little: they lower the texture
    residue further (about 1% of a step edge's peak after 3 folds, 0.4-0.9% after 8),
    not the edges; seams computed with 3 or 8 folds run along edges of the same strength.
    Together this is about 5x cheaper than eight folds of every scale at full resolution
    (0.83 s instead of 4.3 s for the 288 photos of a 1024 x 1024 collage).

    Parameters
    ----------
    luma : (h, w) ndarray
        Luminance of the photo in [0, 1], in the photo's own frame.
    scales : int
        Number of scales ``M + 1 >= 1``; Gaussian radii 1, 2, 4, ... (``sigma = r / 2``).
        Three scales catch both prominent details and large object outlines.
    corner_radius : int
        Median radius of the corner map at the finest scale, ``>= 1``.
    corner_iterations : int
        Most folds of the corner map per scale, ``>= 1`` (it stops earlier once the
        local median is below 1/255 of the range on 99% of the pixels).

    Returns
    -------
    (h, w) float32 ndarray
        Edge strength in [0, 1], high on object edges, ~0 in flat and textured regions.
    """
    luma = check_image_2d(luma, "luma")
    check_finite_real(luma, "luma")
    scales = check_count(scales, "scales")
    corner_radius = check_count(corner_radius, "corner_radius")
    corner_iterations = check_count(corner_iterations, "corner_iterations")
    image = np.ascontiguousarray(luma, dtype=np.float32)
    box = (0, 0, image.shape[0], image.shape[1])
    return _edge_weight_box(image, box, scales, corner_radius, corner_iterations)


def _line_peak(radius: float) -> float:
    """Value of ``G_R`` applied to an infinite two-pixel-wide boundary line, on the line."""
    half = int(math.ceil(2.0 * radius)) + 4
    stripe = np.zeros((3, 2 * half + 2), dtype=np.float32)
    stripe[:, half : half + 2] = 1.0
    blurred = gaussian_blur(stripe, radius)
    return float(blurred[1, half])


def boundary_proximity(labels: np.ndarray, *, radius: float) -> np.ndarray:
    """Proximity ``v = G_R(TileBoundary)`` to the original Voronoi boundaries (eq 5.3 / 7.10).

    ``TileBoundary`` marks every pixel with a 4-neighbour of another label (so a boundary
    is two pixels wide, one on each side). It is blurred with ``G_R`` (``sigma = R / 2``)
    and divided by the blurred value on a straight boundary, then clipped, so that
    ``v = 1`` on the boundaries (also at junctions) and falls off like a Gaussian of the
    distance to them. Multiplying the photos' edges by ``v`` keeps the new path-cost
    boundaries near the old ones, which guided the matching (thesis 5.2.1).

    Parameters
    ----------
    labels : (H, W) int ndarray
        Labels of the ORIGINAL (Euclidean) Voronoi tiling.
    radius : float
        ``R >= 0``, on the order of the distance across which tiles are blended
        (about the largest feather radius); 0 returns the binary boundary map.

    Returns
    -------
    (H, W) float32 ndarray
        ``v`` in [0, 1], 1 on tile boundaries (all zeros for a single tile).
    """
    labels = check_labels(labels)
    check_non_negative(radius, "radius")
    boundary = np.zeros(labels.shape, dtype=bool)
    vertical = labels[1:, :] != labels[:-1, :]
    horizontal = labels[:, 1:] != labels[:, :-1]
    boundary[1:, :] |= vertical
    boundary[:-1, :] |= vertical
    boundary[:, 1:] |= horizontal
    boundary[:, :-1] |= horizontal
    marks = boundary.astype(np.float32)
    if radius == 0 or not boundary.any():
        return marks
    blurred = gaussian_blur(marks, radius) * np.float32(1.0 / _line_peak(radius))
    return np.clip(blurred, 0.0, 1.0)


def combined_edge_weight(
    photos: Sequence[np.ndarray],
    offsets: np.ndarray,
    labels_shape: tuple[int, int],
    proximity: np.ndarray | None,
    *,
    scales: int = 3,
    corner_radius: int = 3,
    corner_iterations: int = DEFAULT_CORNER_ITERATIONS,
    regions: Sequence[Sequence[int]] | np.ndarray | None = None,
    threads: int = EDGE_THREADS,
) -> np.ndarray:
    """Edge-weight map ``e_final = max_k e(I_k) * v`` of a set of placed photos (eq 5.2 / 7.9).

    Each ``e(I_k)`` (:func:`edge_weight`) is computed on the photo's luminance in its own
    frame (only on the part within reach of the collage, or of its region), pasted at its
    offset, and the maximum is taken over the photos overlapping each collage pixel; the
    maximum is then weighted by the boundary proximity ``v`` (:func:`boundary_proximity`).
    Pixels covered by no photo get 0. The steps: :func:`_check_edge_inputs`, then per
    photo :func:`_photo_window` and :func:`_edge_weight_box`.

    ``regions`` restricts each photo to where it can matter: photo ``k`` takes part in
    the maximum only inside ``regions[k]``, and its edges are computed only there, plus
    the context each scale needs, on the photo's own block grid, so the values inside are
    those of the unrestricted computation (up to the corner map's per-window
    quantisation). A photo shows only where path-cost partitioning gives its tile pixels;
    its edges elsewhere would only steer seams between other tiles, which do not show it.
    A tile's path-cost region stays close to its Voronoi tile: an edge at distance ``d``
    from the old boundary pulls the seam only while its crossing cost ``X v(d)``
    (``X`` about 2.5-2.8 for a unit step, ``v`` the proximity of radius ``R``) exceeds the
    ``2 d base_cost`` the move costs, so seams move less than about ``R`` (measured on a
    1024 x 1024 collage: at most 8 px beyond the Voronoi tile, with ``R`` = 25, 11 and
    5 px on its three levels). The feathering then reads the strength within its spread
    (half the largest feather radius) of the seam. So a tile's bounding box grown by
    ``R`` plus the feather spread is a safe region: on that collage the mean edge
    weight of the shown photo along the seams is the same as without regions (within
    1e-4), for 30% less work (0.58 s instead of 0.83 s for 288 photos; bounding boxes
    grown by ``2 R``: 0.63 s).

    Parameters
    ----------
    photos : sequence of (h_k, w_k, 3) ndarray
        Placed RGB photos in [0, 1].
    offsets : (K, 2) int ndarray
        Collage ``(row, col)`` of each photo's top-left pixel (may be negative).
    labels_shape : tuple of int
        ``(H, W)`` of the collage.
    proximity : (H, W) ndarray or None
        ``v`` in [0, 1]; None means 1 everywhere (no preference for the old boundaries).
    scales, corner_radius, corner_iterations : int
        Passed to :func:`edge_weight`.
    regions : (K, 4) int array-like, optional
        Per photo the collage box ``(r0, c0, r1, c1)`` (exclusive ends, may stick out of
        the canvas, may be empty) where it can win pixels, e.g. its tile's bounding box
        grown by ``ceil(R + feather / 2)``. None: everywhere it covers.
    threads : int
        Photos whose ``e(I_k)`` is computed at once, >= 1 (OpenCV's filters release the
        GIL): the maximum is taken in the photos' order whatever the count, so the map
        is the same bit for bit.

    Returns
    -------
    (H, W) float32 ndarray
        ``e_final`` in [0, 1].
    """
    photos, offsets = check_placements(photos, offsets)
    shape, (scales, corner_radius, corner_iterations) = _check_edge_inputs(
        labels_shape, proximity, scales, corner_radius, corner_iterations)
    threads = check_count(threads, "threads")
    boxes = None if regions is None else check_regions(regions, len(photos))
    # Context kept around the wanted part so that blurs and medians see real content.
    margin = _scale_context(scales - 1, corner_radius)

    def one(k: int) -> tuple[tuple[int, int, int, int], np.ndarray] | None:
        found = _photo_window(photos[k].shape[:2], offsets[k], shape,
                              None if boxes is None else boxes[k], margin, 2 ** (scales - 1))
        if found is None:
            return None
        box, (p0, q0, p1, q1), inner = found
        return box, _edge_weight_box(luminance(photos[k][p0:p1, q0:q1]), inner, scales,
                                     corner_radius, corner_iterations)

    out = np.zeros(shape, dtype=np.float32)

    def merge(future: Future) -> None:
        found = future.result()
        if found is not None:
            (r0, c0, r1, c1), edges = found
            np.maximum(out[r0:r1, c0:c1], edges, out=out[r0:r1, c0:c1])

    with ThreadPoolExecutor(max_workers=threads) as pool:
        # at most 2 photos a thread in flight: a few windows held, not every photo's
        pending: deque[Future] = deque()
        for k in range(len(photos)):
            pending.append(pool.submit(one, k))
            if len(pending) > 2 * threads:
                merge(pending.popleft())
        while pending:
            merge(pending.popleft())
    if proximity is not None:
        out *= proximity.astype(np.float32)
    return out


def _check_edge_inputs(labels_shape: tuple[int, int], proximity: np.ndarray | None,
                       scales: int, corner_radius: int, corner_iterations: int
                       ) -> tuple[tuple[int, int], tuple[int, int, int]]:
    """:func:`combined_edge_weight`'s collage shape ``(H, W)`` and the counts of eq 5.1
    (scales, corner radius, folds) as ints, after checking them and the proximity map
    ``v`` of eq 5.3 against the shape (ValueError)."""
    if len(labels_shape) != 2 or any(int(s) != s or s < 1 for s in labels_shape):
        msg = f"labels_shape must be two positive integers (H, W), got {tuple(labels_shape)}"
        raise ValueError(msg)
    shape = (int(labels_shape[0]), int(labels_shape[1]))
    if proximity is not None:
        check_map(proximity, "proximity", shape, of="labels_shape")
    counts = (check_count(scales, "scales"), check_count(corner_radius, "corner_radius"),
              check_count(corner_iterations, "corner_iterations"))
    return shape, counts


def _photo_window(
    photo_shape: tuple[int, int],
    offset: np.ndarray,
    shape: tuple[int, int],
    region: np.ndarray | None,
    margin: int,
    coarsest: int,
) -> tuple[tuple[int, int, int, int], tuple[int, int, int, int], tuple[int, int, int, int]] | None:
    """Where one placed photo's ``e(I)`` (eq 5.1) enters the maximum of eq 5.2.

    Returns the collage box ``(r0, c0, r1, c1)`` the photo covers (within its
    ``region`` if given), the window of the photo (own frame) that is read: that part
    grown by ``margin`` and starting on the coarsest block grid of the whole photo (so
    regions do not move the blocks), and the part's box in the window's frame; None if
    the photo covers nothing there.
    """
    height, width = photo_shape
    off_r, off_c = int(offset[0]), int(offset[1])
    r0, c0, r1, c1 = clip_box((off_r, off_c, off_r + height, off_c + width), shape)
    if region is not None:
        g0, h0, g1, h1 = region
        r0, c0, r1, c1 = max(r0, g0), max(c0, h0), min(r1, g1), min(c1, h1)
    if r0 >= r1 or c0 >= c1:
        return None
    p0 = max(r0 - off_r - margin, 0) // coarsest * coarsest
    q0 = max(c0 - off_c - margin, 0) // coarsest * coarsest
    p1 = min(r1 - off_r + margin, height)
    q1 = min(c1 - off_c + margin, width)
    inner = (r0 - off_r - p0, c0 - off_c - q0, r1 - off_r - p0, c1 - off_c - q0)
    return (int(r0), int(c0), int(r1), int(c1)), (p0, q0, p1, q1), inner


# --------------------------------------------------------------------------- path cost


def _grid_graph(
    cost: np.ndarray, mask: np.ndarray | None, base: float, connectivity: int
) -> tuple[csr_array, np.ndarray]:
    """Symmetric directed CSR graph of the pixel grid with seam-cost edge weights.

    The nodes are the pixels of ``mask`` (all pixels without one), numbered in raster
    order; the second result gives each pixel's node, -1 off the mask. Every node has
    exactly ``connectivity`` out-edges; a neighbour outside the image or the mask is
    replaced by a self-loop, which Dijkstra ignores, so the CSR arrays are built by plain
    reshapes (no sorting). With a mask only its pixels are gathered, so a refinement pass
    over a quarter of the collage builds and searches a graph a quarter of the size.
    """
    height, width = cost.shape
    steps = [(0, 1), (1, 0), (0, -1), (-1, 0)]
    if connectivity == 8:
        steps += [(1, 1), (1, -1), (-1, 1), (-1, -1)]
    n = height * width if mask is None else int(np.count_nonzero(mask))
    index_type = np.int32 if (height + 2) * (width + 2) * len(steps) < np.iinfo(np.int32).max \
        else np.int64
    node = np.full((height + 2, width + 2), -1, dtype=index_type)
    inner = node[1:-1, 1:-1]
    if mask is None:
        inner[...] = np.arange(n, dtype=index_type).reshape(height, width)
    else:
        inner[mask] = np.arange(n, dtype=index_type)
    node_of = node.ravel()
    stride = width + 2
    position = np.flatnonzero(node_of >= 0).astype(index_type)  # node order = raster order
    padded = np.pad(cost.astype(np.float64), 1, mode="edge").ravel()
    own = padded[position]
    itself = np.arange(n, dtype=index_type)
    neighbours = np.empty((n, len(steps)), dtype=index_type)
    weights = np.empty((n, len(steps)), dtype=np.float64)
    for k, (dr, dc) in enumerate(steps):
        other = position + index_type(dr * stride + dc)
        found = node_of[other]
        neighbours[:, k] = np.where(found >= 0, found, itself)
        if dr == 0 or dc == 0:
            weights[:, k] = base + 0.5 * (own + padded[other])
        else:
            # A diagonal step pays the dearer of the two diagonals of its 2x2 block, so it
            # cannot slip between two edge pixels that touch only at a corner.
            beside = padded[position + index_type(dr * stride)]
            across = padded[position + index_type(dc)]
            dearer = np.maximum(0.5 * (own + padded[other]), 0.5 * (beside + across))
            weights[:, k] = math.sqrt(2.0) * (base + dearer)
    indptr = np.arange(0, n * len(steps) + 1, len(steps), dtype=index_type)
    graph = csr_array((weights.reshape(-1), neighbours.reshape(-1), indptr), shape=(n, n))
    return graph, inner


def path_cost_labels(
    sites: np.ndarray,
    cost: np.ndarray,
    *,
    allowed: np.ndarray | None = None,
    fallback_labels: np.ndarray | None = None,
    mask: np.ndarray | None = None,
    base_cost: float = 0.05,
    connectivity: int = 8,
    downsample: int = 1,
) -> np.ndarray:
    """Path-cost Voronoi partition: each pixel joins the site of least path cost (thesis 5.2.1).

    The distance from a pixel to a site is the cost of the cheapest path between them
    through the pixel grid, found for all sites at once by a multi-source Dijkstra
    (``O(N log N)`` in pixels, thesis 5.2.1 after Mould). Stepping between neighbours
    ``p, q`` costs ``base_cost + (cost[p] + cost[q]) / 2`` (times ``sqrt 2`` diagonally).

    Direction of the cost: ``cost`` is the edge weight ``e_final`` (:func:`combined_edge_weight`),
    HIGH on strong photo edges. Crossing an edge is then expensive, so a region's growth
    stops at the edge ("the least cost path will not pass through the edge, but go around
    it", thesis 5.2.1) and the region of the site on the other side, which need not cross
    it, fills up to the edge: the two regions meet ON the edge, and objects are carved
    out whole. With a uniform ``cost`` this is the plain Voronoi diagram, up to the
    octagonal approximation of Euclidean distance by 8-connected paths (exact for sites on
    an axis-aligned grid; about 98% of pixels agree for random sites).

    Parameters
    ----------
    sites : (K, 2) ndarray
        ``(row, col)`` of each site, rounded to the nearest pixel (clipped into the image).
        Sites outside ``mask``, and all but one of several sites on the same pixel, grow no
        region.
    cost : (H, W) ndarray
        Non-negative, finite edge weight per pixel, about [0, 1].
    allowed : (K, 4) int ndarray, optional
        Per site the rectangle ``(r0, c0, r1, c1)`` (exclusive ends) its photo covers
        (:func:`photo_bboxes`). A pixel won by a site outside its rectangle takes
        ``fallback_labels`` at that pixel instead. Requires ``fallback_labels``.
    fallback_labels : (H, W) int ndarray, optional
        Label used where the winner's photo does not reach (and for mask pixels no site
        can reach); the plain Voronoi labels, whose photos always cover their tiles.
    mask : (H, W) bool ndarray, optional
        Only mask pixels take part (paths stay inside it); the others get -1. For
        refinement passes that re-partition only the active region.
    base_cost : float
        Cost of one step on a pixel without edges, ``> 0``. It sets how far a boundary
        may move to reach an edge: moving a boundary by ``d`` pixels lengthens one
        region's paths by ``2 d`` steps, so an edge whose crossing costs ``X`` (the sum
        of ``cost`` across it) attracts a boundary from up to ``X / (2 base_cost)``
        pixels. A unit step edge sums to about 2.5-2.8 in :func:`edge_weight`, so at the
        default 0.05 it pulls a boundary from up to ~25-28 pixels times its proximity
        weight ``v``; weaker or farther edges pull less.
    connectivity : {4, 8}
        Pixel neighbourhood; 8 gives more isotropic (octagonal) distances.
    downsample : int
        Solve on a grid ``downsample`` times coarser per side (cost area-averaged and
        scaled so path costs stay those of the full grid), then upsample the labels:
        ``downsample^2`` times fewer nodes for seams accurate to ``downsample`` pixels.
        ``allowed`` and ``fallback_labels`` are applied at full resolution.

    Returns
    -------
    (H, W) int32 ndarray
        Site index per pixel in ``[0, K)``, -1 outside ``mask`` (and where no site and
        no fallback reaches).

    Notes
    -----
    The steps: :func:`_check_path_inputs`, :func:`_coarse_labels` (with ``downsample``)
    or :func:`_dijkstra_labels` (:func:`_seed_pixels`, :func:`_grid_graph`, scipy's
    compiled Dijkstra), :func:`_apply_fallback`.
    """
    sites, cost, allowed, fallback_labels, mask = _check_path_inputs(
        sites, cost, allowed, fallback_labels, mask, base_cost, connectivity, downsample)
    if downsample > 1:
        out = _coarse_labels(sites, cost, mask, float(base_cost), connectivity, int(downsample))
    else:
        out = _dijkstra_labels(sites, cost, mask, float(base_cost), connectivity)
    return _apply_fallback(out, mask, allowed, fallback_labels)


def _check_path_inputs(
    sites: np.ndarray,
    cost: np.ndarray,
    allowed: np.ndarray | None,
    fallback_labels: np.ndarray | None,
    mask: np.ndarray | None,
    base_cost: float,
    connectivity: int,
    downsample: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None, np.ndarray | None]:
    """:func:`path_cost_labels`'s arguments checked (ValueError before any work); returns
    ``(sites, cost, allowed, fallback_labels, mask)`` as float64, 2-D, int and bool arrays."""
    sites = np.asarray(sites, dtype=np.float64)
    if sites.ndim != 2 or sites.shape[1] != 2 or sites.shape[0] == 0:
        msg = f"sites must have shape (K, 2) with K >= 1, got {sites.shape}"
        raise ValueError(msg)
    if not np.all(np.isfinite(sites)):
        msg = "sites must be finite"
        raise ValueError(msg)
    cost = check_image_2d(cost, "cost")
    check_finite_real(cost, "cost")
    if np.any(cost < 0):
        msg = "cost must be non-negative"
        raise ValueError(msg)
    shape = cost.shape
    n_sites = sites.shape[0]
    if allowed is not None:
        allowed = np.asarray(allowed)
        check_shape(allowed, "allowed", (n_sites, 4), of="one box per site")
        if fallback_labels is None:
            msg = "allowed requires fallback_labels (the label used outside a photo's box)"
            raise ValueError(msg)
    if fallback_labels is not None:
        fallback_labels = check_labels(fallback_labels, "fallback_labels", shape=shape, of="cost")
    if mask is not None:
        mask = check_map(mask, "mask", shape, of="cost").astype(bool)
    if not base_cost > 0:
        msg = f"base_cost must be > 0, got {base_cost}"
        raise ValueError(msg)
    if connectivity not in (4, 8):
        msg = f"connectivity must be 4 or 8, got {connectivity}"
        raise ValueError(msg)
    if not (isinstance(downsample, int | np.integer) and downsample >= 1):
        msg = f"downsample must be an integer >= 1, got {downsample!r}"
        raise ValueError(msg)
    return sites, cost, allowed, fallback_labels, mask


def _coarse_labels(sites: np.ndarray, cost: np.ndarray, mask: np.ndarray | None,
                   base_cost: float, connectivity: int, factor: int) -> np.ndarray:
    """The path-cost partition of thesis 5.2.1 solved on a grid ``factor`` times coarser
    per side and repeated back to full resolution (-1 off ``mask``).

    The edge weight ``e_final`` (eq 5.2) is area-averaged and multiplied by ``factor``,
    the base cost too, so a coarse step costs what the ``factor`` fine steps it stands
    for cost: path costs, hence the seams, stay those of the full grid to ``factor``
    pixels."""
    height, width = cost.shape
    small = (-(-height // factor), -(-width // factor))
    small_cost = cv2.resize(cost.astype(np.float32), (small[1], small[0]),
                            interpolation=cv2.INTER_AREA) * factor
    small_mask = None
    if mask is not None:
        small_mask = cv2.resize(mask.astype(np.float32), (small[1], small[0]),
                                interpolation=cv2.INTER_AREA) > 0.5
    coarse = _dijkstra_labels(sites / factor, small_cost, small_mask, base_cost * factor,
                              connectivity)
    out = np.repeat(np.repeat(coarse, factor, axis=0), factor, axis=1)[:height, :width]
    out = np.ascontiguousarray(out, dtype=np.int32)
    if mask is not None:
        out[~mask] = -1
    return out


def _seed_pixels(sites: np.ndarray, shape: tuple[int, int], mask: np.ndarray | None
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each site's pixel (rounded, clipped into the image) and the sites that grow a
    region: inside ``mask``, and the first of several sites on one pixel."""
    height, width = shape
    pixel_r = np.clip(np.rint(sites[:, 0]), 0, height - 1).astype(np.int64)
    pixel_c = np.clip(np.rint(sites[:, 1]), 0, width - 1).astype(np.int64)
    active = np.ones(len(sites), dtype=bool) if mask is None else mask[pixel_r, pixel_c]
    _, first = np.unique(pixel_r * width + pixel_c, return_index=True)
    unique_site = np.zeros(len(sites), dtype=bool)
    unique_site[first] = True
    return pixel_r, pixel_c, np.flatnonzero(active & unique_site)


def _dijkstra_labels(sites: np.ndarray, cost: np.ndarray, mask: np.ndarray | None,
                     base_cost: float, connectivity: int) -> np.ndarray:
    """The path-cost Voronoi partition of thesis 5.2.1 at the grid's own resolution: one
    multi-source Dijkstra from the seed pixels over :func:`_grid_graph` (step costs from
    the edge weight ``e_final`` of eq 5.2), each pixel labelled with the site its
    cheapest path starts from; -1 off ``mask`` and where no site reaches.

    scikit-image's compiled ``MCP_Geometric`` (multi-source, 8-connected) was measured as
    a replacement: on a 512 x 512 grid with 200 sites its ``find_costs`` alone took as
    long as building the graph and running the Dijkstra here (0.25-0.4 s each, loaded
    2-core machine), before labelling the pixels from its traceback, and it prices a
    diagonal step by its two ends only, without the dearer-diagonal rule of
    :func:`_grid_graph`."""
    shape = cost.shape
    pixel_r, pixel_c, seeds = _seed_pixels(sites, shape, mask)
    out = np.full(shape, -1, dtype=np.int32)
    if not seeds.size:
        return out
    graph, node = _grid_graph(cost, mask, base_cost, connectivity)
    seed_nodes = node[pixel_r[seeds], pixel_c[seeds]]
    _, _, sources = dijkstra(
        graph, directed=True, indices=seed_nodes, min_only=True, return_predecessors=True
    )
    site_of_node = np.full(graph.shape[0], -1, dtype=np.int32)
    site_of_node[seed_nodes] = seeds.astype(np.int32)
    winners = np.where(sources >= 0, site_of_node[np.maximum(sources, 0)], -1)
    if mask is None:
        return winners.astype(np.int32).reshape(shape)
    out[mask] = winners
    return out


def _apply_fallback(out: np.ndarray, mask: np.ndarray | None, allowed: np.ndarray | None,
                    fallback_labels: np.ndarray | None) -> np.ndarray:
    """Pixels no site reached, or won by a site whose photo does not cover them, take
    ``fallback_labels`` (in place; returns ``out``)."""
    if fallback_labels is None:
        return out
    height, width = out.shape
    replace = out < 0 if mask is None else mask & (out < 0)
    if allowed is not None:
        # Per pixel the winner's box, gathered column by column (rows and columns
        # broadcast), instead of an (H, W, 4) array of boxes.
        winner = np.maximum(out, 0)
        boxes = np.asarray(allowed, dtype=np.int64)
        rows = np.arange(height)[:, None]
        cols = np.arange(width)[None, :]
        outside_box = (
            (rows < boxes[:, 0][winner]) | (cols < boxes[:, 1][winner])
            | (rows >= boxes[:, 2][winner]) | (cols >= boxes[:, 3][winner])
        )
        replace |= (out >= 0) & outside_box
    out[replace] = fallback_labels[replace]
    return out
