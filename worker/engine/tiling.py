"""Collage tilings: centroidal Voronoi tessellations of the target (thesis 4.2, ALGORITHM.md 3).

A tiling of an ``(H, W)`` target is a set of ``K`` sites and a label image
assigning every pixel to its nearest site. The sites are placed by Lloyd's
algorithm with a feature map as mass (density) function, so that sites gather
where the target has structure while tiles stay compact, convex and of roughly
equal area. Tiles are meant to *contain* edges, not follow them: the matching,
not the tiling, reproduces the target's structures (thesis 4.2).

Coordinates are ``(row, col)`` in pixels of the target; pixel ``(i, j)`` has its
centre at ``(i, j)``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

from worker.engine._checks import check_count, check_finite_real, check_image_2d

__all__ = ["Tiling", "centroidal_voronoi", "tile_counts"]

# Reference size of the thesis's tile counts: about 10 tiles for a 640x480 target.
_REFERENCE_PIXELS = 640 * 480


@dataclass(frozen=True, eq=False)
class Tiling:
    """A partition of an image into ``K`` tiles, each the cell of one site.

    Compared by identity (``eq=False``): element-wise array equality has no single truth
    value; compare ``sites`` and ``labels`` with ``np.array_equal``.

    Attributes
    ----------
    sites : (K, 2) float64 ndarray
        ``(row, col)`` of each tile's site, in image pixels.
    labels : (H, W) int32 ndarray
        Tile index of every pixel, in ``[0, K)``; every index labels at least one pixel.
    """

    sites: np.ndarray
    labels: np.ndarray

    def __post_init__(self) -> None:
        if self.sites.ndim != 2 or self.sites.shape[1] != 2:
            msg = f"sites must have shape (K, 2), got {self.sites.shape}"
            raise ValueError(msg)
        if self.labels.ndim != 2:
            msg = f"labels must be a 2-D (H, W) array, got shape {self.labels.shape}"
            raise ValueError(msg)

    @property
    def n_tiles(self) -> int:
        """Number of tiles ``K``."""
        return int(self.sites.shape[0])

    @property
    def shape(self) -> tuple[int, int]:
        """``(H, W)`` of the tiled image."""
        return (int(self.labels.shape[0]), int(self.labels.shape[1]))

    def areas(self) -> np.ndarray:
        """Pixel count of each tile, ``(K,)`` int64."""
        return np.bincount(self.labels.ravel(), minlength=self.n_tiles)

    def bboxes(self) -> np.ndarray:
        """Bounding box of each tile, ``(K, 4)`` int64 ``(r0, c0, r1, c1)``, exclusive ends.

        A tile without pixels (not produced by :func:`centroidal_voronoi`) gets ``(0, 0, 0, 0)``.
        """
        slices = ndimage.find_objects(self.labels + 1, max_label=self.n_tiles)
        out = np.zeros((self.n_tiles, 4), dtype=np.int64)
        for k, box in enumerate(slices):
            if box is not None:
                out[k] = (box[0].start, box[1].start, box[0].stop, box[1].stop)
        return out

    def centroids(self) -> np.ndarray:
        """Unweighted centroid ``(row, col)`` of each tile, ``(K, 2)`` float64.

        A tile without pixels gets its site.
        """
        flat = self.labels.ravel()
        rows, cols = np.indices(self.labels.shape)
        area = np.bincount(flat, minlength=self.n_tiles).astype(np.float64)
        sum_r = np.bincount(flat, weights=rows.ravel(), minlength=self.n_tiles)
        sum_c = np.bincount(flat, weights=cols.ravel(), minlength=self.n_tiles)
        out = np.array(self.sites, dtype=np.float64, copy=True)
        filled = area > 0
        out[filled, 0] = sum_r[filled] / area[filled]
        out[filled, 1] = sum_c[filled] / area[filled]
        return out


def _pixel_centres(shape: tuple[int, int], scale: float) -> tuple[np.ndarray, np.ndarray]:
    """Row and column centres of the pixels of ``shape`` resampled by ``scale``.

    Returned in full-resolution pixel coordinates: coarse pixel ``i`` covers
    ``[i, i + 1) * H / h`` in pixel edges, so its centre is ``(i + 0.5) * H / h - 0.5``.
    """
    height, width = shape
    coarse_h = max(1, round(height * scale))
    coarse_w = max(1, round(width * scale))
    rows = (np.arange(coarse_h) + 0.5) * (height / coarse_h) - 0.5
    cols = (np.arange(coarse_w) + 0.5) * (width / coarse_w) - 0.5
    return rows, cols


# Pixels labelled per k-d tree query: bounds the temporary memory for large targets.
_QUERY_CHUNK = 1 << 20
# Grid points per side of a block at most (see _nearest_site); a grid narrower than two
# blocks is queried point by point.
_MAX_BLOCK = 16


def _query(tree: cKDTree, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """Index of the nearest site of each point ``(rows[i], cols[i])``, in chunks."""
    out = np.empty(rows.size, dtype=np.int64)
    for start in range(0, rows.size, _QUERY_CHUNK):
        stop = start + _QUERY_CHUNK
        points = np.column_stack([rows[start:stop], cols[start:stop]])
        _, nearest = tree.query(points, k=1, workers=-1)
        out[start:stop] = nearest
    return out


def _block_corners(length: int, step: int) -> tuple[np.ndarray, np.ndarray]:
    """Corner indices ``0, step, 2 step, ..., length - 1`` of blocks along one axis, and
    the block each index ``0..length-1`` falls in (the last index in the last block)."""
    corners = np.unique(np.append(np.arange(0, length, step), length - 1))
    block = np.searchsorted(corners, np.arange(length), side="right") - 1
    return corners, np.minimum(block, max(corners.size - 2, 0))


def _nearest_site(sites: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """``(len(rows), len(cols))`` index of the nearest site of every grid point.

    Voronoi cells are convex, so a block of grid points whose four corner points have
    the same nearest site lies in that site's cell: the k-d tree is asked for the
    corners of the blocks, and then only for the points of the blocks a cell boundary
    crosses. The corners cost ``1 / s^2`` of the points for blocks of ``s x s``, the
    crossed blocks about ``2.3 s / d`` for cells ``d`` points wide (measured), so
    ``s = (0.9 d)^(1/3)`` is about the cheapest: 2-3x fewer queries for cells 15-35 points
    wide, 6-9x for 100-200 (the collage's tiles at 1024 px). The result is the
    k-d tree's nearest site of every point, as if each were queried (``rows`` and
    ``cols`` ascending; a point exactly on a bisector may take either site, as in the
    k-d tree).
    """
    tree = cKDTree(sites)
    cell = np.sqrt(rows.size * cols.size / max(len(sites), 1))
    step = int(np.clip(round((0.9 * cell) ** (1.0 / 3.0)), 1, _MAX_BLOCK))
    if step < 2 or min(rows.size, cols.size) < 2 * step:
        grid_r, grid_c = np.meshgrid(rows, cols, indexing="ij")
        return _query(tree, grid_r.ravel(), grid_c.ravel()).reshape(rows.size, cols.size)
    corner_r, block_r = _block_corners(rows.size, step)
    corner_c, block_c = _block_corners(cols.size, step)
    grid_r, grid_c = np.meshgrid(rows[corner_r], cols[corner_c], indexing="ij")
    corner = _query(tree, grid_r.ravel(), grid_c.ravel()).reshape(grid_r.shape)
    first = corner[:-1, :-1]
    uniform = (first == corner[1:, :-1]) & (first == corner[:-1, 1:]) & (first == corner[1:, 1:])
    out = first[block_r[:, None], block_c[None, :]]
    mixed_r, mixed_c = np.nonzero(~uniform[block_r[:, None], block_c[None, :]])
    out[mixed_r, mixed_c] = _query(tree, rows[mixed_r], cols[mixed_c])
    return out


def _initial_sites(density: np.ndarray, n_tiles: int, rng: np.random.Generator) -> np.ndarray:
    """``n_tiles`` distinct pixels drawn with probability proportional to ``density``.

    Each site is jittered uniformly within its pixel so that no two sites coincide
    and no Voronoi bisector is exactly degenerate on the pixel grid.
    """
    flat = density.ravel().astype(np.float64)
    positive = np.count_nonzero(flat)
    if positive < n_tiles:
        # Too few pixels with mass: the remaining sites come uniformly from the rest.
        flat = flat + (flat.max() * 1e-9)
    probability = flat / flat.sum()
    chosen = rng.choice(flat.size, size=n_tiles, replace=False, p=probability)
    rows, cols = np.unravel_index(np.sort(chosen), density.shape)
    jitter = rng.uniform(-0.5, 0.5, size=(n_tiles, 2))
    return np.column_stack([rows, cols]).astype(np.float64) + jitter


def centroidal_voronoi(
    density: np.ndarray,
    n_tiles: int,
    *,
    iterations: int = 7,
    rng: np.random.Generator | int | None = None,
    label_scale: float = 0.5,
) -> Tiling:
    """Centroidal Voronoi tessellation of an image by Lloyd's algorithm (thesis 4.2, 7.1).

    The initial sites are ``n_tiles`` distinct pixels drawn at random with probability
    proportional to ``density`` (thesis figure 4.7b). Each Lloyd iteration labels every
    pixel by its nearest site and moves each site to the ``density``-weighted centroid
    (centre of mass) of its cell (figure 4.7c); a cell without mass keeps its site. The
    thesis uses seven iterations.

    The iterations label a grid resampled by ``label_scale`` per side (the density is
    area-averaged onto it): at the default 1/2 this is four times cheaper than full
    resolution and moves the centroids by far less than a pixel for tiles of a few
    hundred pixels or more. The returned labels are computed once, at full resolution,
    from the final sites.

    Parameters
    ----------
    density : (H, W) ndarray
        Mass function, finite and ``>= 0`` with a positive sum; in the collage the
        edge/feature map of the target, so that sites gather where there is structure.
    n_tiles : int
        Number of sites ``K``, ``1 <= K <= H * W``.
    iterations : int
        Number of Lloyd iterations (0 returns the Voronoi diagram of the random sites).
    rng : numpy.random.Generator, int or None
        Random generator or seed for the initial sites; a seed reproduces the tiling.
    label_scale : float
        Resampling factor per side of the grid labelled during the iterations, in (0, 1].

    Returns
    -------
    Tiling
        ``K' <= K`` sites and ``(H, W)`` int32 labels in ``[0, K')``, every label non-empty.
        ``K' < K`` only if some cell contains no pixel centre at full resolution (two sites
        within a pixel of each other); such cells are dropped and the labels renumbered.
    """
    density = check_image_2d(density, "density")
    check_finite_real(density, "density")
    if np.any(density < 0):
        msg = "density must be non-negative"
        raise ValueError(msg)
    if not float(density.sum(dtype=np.float64)) > 0.0:
        msg = "density must have a positive sum"
        raise ValueError(msg)
    if isinstance(n_tiles, bool) or int(n_tiles) != n_tiles:
        msg = f"n_tiles must be an integer, got {n_tiles!r}"
        raise ValueError(msg)
    n_tiles = int(n_tiles)
    if not 1 <= n_tiles <= density.size:
        msg = f"n_tiles must be in [1, {density.size}] (the number of pixels), got {n_tiles}"
        raise ValueError(msg)
    if iterations < 0:
        msg = f"iterations must be >= 0, got {iterations}"
        raise ValueError(msg)
    if not 0.0 < label_scale <= 1.0:
        msg = f"label_scale must be in (0, 1], got {label_scale}"
        raise ValueError(msg)

    generator = np.random.default_rng(rng)
    shape = (int(density.shape[0]), int(density.shape[1]))
    mass_full = density.astype(np.float32)
    sites = _initial_sites(mass_full, n_tiles, generator)
    if iterations > 0:
        sites = _lloyd(mass_full, sites, iterations=iterations, label_scale=label_scale)
    return _final_tiling(sites, shape)


def _lloyd(
    mass_full: np.ndarray, sites: np.ndarray, *, iterations: int, label_scale: float
) -> np.ndarray:
    """Lloyd's algorithm on the ``label_scale`` grid (thesis 4.2, figure 4.7c).

    Each of the ``iterations`` labels every grid point by its nearest site and moves each
    site to the mass-weighted centroid of its cell; a cell without mass keeps its site.
    ``mass_full`` is the ``(H, W)`` float32 density, area-averaged onto the grid; returns
    the moved ``(K, 2)`` sites (the input is not mutated).
    """
    n_tiles = sites.shape[0]
    shape = (int(mass_full.shape[0]), int(mass_full.shape[1]))
    rows, cols = _pixel_centres(shape, label_scale)
    if (rows.size, cols.size) == shape:
        mass = mass_full.astype(np.float64)
    else:
        size = (cols.size, rows.size)
        mass = cv2.resize(mass_full, size, interpolation=cv2.INTER_AREA).astype(np.float64)
    mass_r = (mass * rows[:, None]).ravel()
    mass_c = (mass * cols[None, :]).ravel()
    mass = mass.ravel()
    for _ in range(iterations):
        cells = _nearest_site(sites, rows, cols).ravel()
        total = np.bincount(cells, weights=mass, minlength=n_tiles)
        sum_r = np.bincount(cells, weights=mass_r, minlength=n_tiles)
        sum_c = np.bincount(cells, weights=mass_c, minlength=n_tiles)
        moved = total > 0
        sites = sites.copy()
        sites[moved, 0] = sum_r[moved] / total[moved]
        sites[moved, 1] = sum_c[moved] / total[moved]
    return sites


def _final_tiling(sites: np.ndarray, shape: tuple[int, int]) -> Tiling:
    """The Voronoi diagram of ``sites`` at full resolution (thesis 4.2), empty cells dropped.

    A cell that contains no pixel centre (two sites within a pixel of each other) is
    removed and the labels renumbered, so every label in ``[0, K')`` is non-empty.
    """
    labels = _nearest_site(sites, *_pixel_centres(shape, 1.0))
    counts = np.bincount(labels.ravel(), minlength=sites.shape[0])
    keep = counts > 0
    if not np.all(keep):
        renumber = np.cumsum(keep) - 1
        labels = renumber[labels]
        sites = sites[keep]
    return Tiling(
        sites=np.ascontiguousarray(sites, dtype=np.float64),
        labels=labels.astype(np.int32),
    )


def tile_counts(
    shape: Sequence[int],
    *,
    initial_tiles: float,
    growth: float,
    levels: int,
) -> list[int]:
    """Number of tiles of each refinement level (thesis 4.2, 7.1; ALGORITHM.md 3).

    Level 0 has ``initial_tiles`` tiles per 640x480 pixels of target (the thesis uses
    about 10 for a 640x480 target), rounded and at least 1; every next level has
    ``growth`` times as many (the thesis divides the mean tile area by 3 to 6 per level).
    Counts are capped at the number of pixels.

    Parameters
    ----------
    shape : sequence of int
        Target shape; its first two entries are ``(H, W)`` (an ``(H, W, 3)`` shape works).
    initial_tiles : float
        Tiles per 640x480 pixels at level 0, ``> 0``.
    growth : float
        Factor between the tile counts of consecutive levels, ``>= 1``.
    levels : int
        Number of levels, ``>= 1``.

    Returns
    -------
    list of int
        ``levels`` tile counts, non-decreasing.
    """
    if len(shape) < 2 or any(int(s) != s or s < 1 for s in shape[:2]):
        msg = f"shape must start with two positive integers (H, W), got {tuple(shape)}"
        raise ValueError(msg)
    if not initial_tiles > 0:
        msg = f"initial_tiles must be > 0, got {initial_tiles}"
        raise ValueError(msg)
    if not growth >= 1:
        msg = f"growth must be >= 1, got {growth}"
        raise ValueError(msg)
    check_count(levels, "levels")
    pixels = int(shape[0]) * int(shape[1])
    first = max(1, round(initial_tiles * pixels / _REFERENCE_PIXELS))
    return [min(pixels, max(1, round(first * growth**level))) for level in range(int(levels))]
