"""Baselines for the quality benchmark: a classical grid photomosaic, with and without a
target overlay, built on the same photo store the engine uses.

- :func:`grid_mosaic`: the target split into square cells; each cell gets the whole library
  photo (centre-cropped to a square, resized to the cell) whose mean CIELAB colour is the
  nearest to the cell's (``scipy.spatial.cKDTree``, repeats allowed). Cells on the right and
  bottom edge are cut by the image border, as in Metapixel.
- :func:`overlay`: ``(1 - alpha) * mosaic + alpha * target``, what most photomosaic tools
  call colour adjustment (alpha 0.3 here).
- :func:`cell_side_for_count`: the square cell side whose cell count is closest to a given
  tile count (to compare with a collage at the same number of tiles).
- :func:`nearest_repeat_cells`: how close two cells showing the same photo come, in cells.

Everything is vectorised: the mosaic is one fancy-indexing of the resized photo squares, no
Python loop over pixels or cells. Public engine API only (``worker.engine.store.Library``,
``worker.engine.metrics``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from scipy.spatial import cKDTree
from skimage.color import rgb2lab

from worker.engine.metrics import tile_statistics

#: Side (px) the photo squares are kept at in memory; cells larger than that are upsampled.
SQUARE_SIDE = 384
#: Side (px) at which a photo square's mean Lab colour is computed.
MEAN_SIDE = 128
OVERLAY_ALPHA = 0.3


@dataclass(frozen=True)
class PhotoSquares:
    """Every library photo centre-cropped to a square.

    ``squares`` is ``(P, S, S, 3)`` uint8 RGB (S = :data:`SQUARE_SIDE`), ``lab_means``
    ``(P, 3)`` the mean CIELAB colour of each square, ``tree`` a ``cKDTree`` over them.
    """

    squares: np.ndarray
    lab_means: np.ndarray
    tree: cKDTree

    def __len__(self) -> int:
        return int(self.squares.shape[0])

    def resized(self, side: int) -> np.ndarray:
        """``(P, side, side, 3)`` float32 RGB in [0, 1]: every square at ``side`` px."""
        interp = cv2.INTER_AREA if side < SQUARE_SIDE else cv2.INTER_CUBIC
        out = np.empty((len(self), side, side, 3), np.float32)
        for i, square in enumerate(self.squares):  # one resize per photo, not per cell
            out[i] = cv2.resize(square, (side, side), interpolation=interp)
        return np.clip(out / 255.0, 0.0, 1.0)


def centre_square(image: np.ndarray) -> np.ndarray:
    """The largest centred square of ``image`` ``(M, N, C)``."""
    h, w = image.shape[:2]
    side = min(h, w)
    top, left = (h - side) // 2, (w - side) // 2
    return image[top : top + side, left : left + side]


def photo_squares(library) -> PhotoSquares:
    """Load every photo's preview (``library.preview(i)``, 768 px) as a centred square."""
    count = len(library)
    if count == 0:
        msg = "the library holds no photos"
        raise ValueError(msg)
    squares = np.empty((count, SQUARE_SIDE, SQUARE_SIDE, 3), np.uint8)
    means = np.empty((count, 3), np.float64)
    for i in range(count):
        square = centre_square(library.preview(i))
        squares[i] = np.round(
            np.clip(
                cv2.resize(square, (SQUARE_SIDE, SQUARE_SIDE), interpolation=cv2.INTER_AREA),
                0.0,
                1.0,
            )
            * 255.0
        )
        small = cv2.resize(square, (MEAN_SIDE, MEAN_SIDE), interpolation=cv2.INTER_AREA)
        means[i] = rgb2lab(np.clip(small, 0.0, 1.0)).reshape(-1, 3).mean(axis=0)
    return PhotoSquares(squares, means, cKDTree(means))


def cell_side_for_count(shape: tuple[int, int], count: int) -> int:
    """Integer square cell side whose cell count ``ceil(H / s) * ceil(W / s)`` is the
    closest to ``count`` (ties: the larger side, i.e. the fewer cells)."""
    if count < 1:
        msg = f"count must be >= 1, got {count}"
        raise ValueError(msg)
    h, w = shape
    guess = math.sqrt(h * w / count)
    best, best_error = 1, math.inf
    for side in range(max(1, int(guess * 0.6)), int(guess * 1.6) + 2):
        error = abs(math.ceil(h / side) * math.ceil(w / side) - count)
        if error <= best_error:
            best, best_error = side, error
    return best


def cell_labels(shape: tuple[int, int], side: int) -> np.ndarray:
    """``(H, W)`` int32 cell index of every pixel, cells ``side`` px, row-major."""
    h, w = shape
    cols = math.ceil(w / side)
    rows = np.arange(h) // side
    columns = np.arange(w) // side
    return (rows[:, None] * cols + columns[None, :]).astype(np.int32)


@dataclass(frozen=True)
class Mosaic:
    image: np.ndarray  # (H, W, 3) float32 RGB
    labels: np.ndarray  # (H, W) int32 cell index
    photo_ids: np.ndarray  # (K,) int64 photo placed in each cell
    side: int


def grid_mosaic(target: np.ndarray, photos: PhotoSquares, *, side: int) -> Mosaic:
    """A classical grid photomosaic of ``target`` with square cells of ``side`` px.

    Parameters
    ----------
    target : (M, N, 3) ndarray
        RGB float image in [0, 1].
    photos : PhotoSquares
        The library, from :func:`photo_squares`.
    side : int
        Cell side in pixels, >= 1.
    """
    if target.ndim != 3 or target.shape[2] != 3:
        msg = f"target must be an (M, N, 3) RGB image, got shape {target.shape}"
        raise ValueError(msg)
    if side < 1:
        msg = f"side must be >= 1, got {side}"
        raise ValueError(msg)
    h, w = target.shape[:2]
    rows, cols = math.ceil(h / side), math.ceil(w / side)
    labels = cell_labels((h, w), side)
    count = rows * cols
    lab = rgb2lab(np.clip(target, 0.0, 1.0)).reshape(-1, 3)
    flat = labels.ravel()
    n = np.bincount(flat, minlength=count).astype(np.float64)
    means = np.stack(
        [np.bincount(flat, weights=lab[:, c], minlength=count) / n for c in range(3)], axis=1
    )
    _, ids = photos.tree.query(means, k=1)
    ids = np.asarray(ids, np.int64)
    tiles = photos.resized(side)[ids]  # (K, s, s, 3)
    full = tiles.reshape(rows, cols, side, side, 3).transpose(0, 2, 1, 3, 4)
    image = full.reshape(rows * side, cols * side, 3)[:h, :w]
    return Mosaic(np.ascontiguousarray(image), labels, ids, side)


def nearest_repeat_cells(mosaic: Mosaic) -> float | None:
    """The smallest distance between two cells of ``mosaic`` showing the same photo, in
    cells of the grid (1: side by side, 1.41: diagonal neighbours); None if no photo
    repeats. The engine's ``tile_statistics`` on the cell map at one pixel per cell, so
    cells cut by the border count as whole cells."""
    cols = int(mosaic.labels[0, -1]) + 1
    cells = np.arange(mosaic.photo_ids.size, dtype=np.int32).reshape(-1, cols)
    return tile_statistics(cells, mosaic.photo_ids)["nearest_repeat_px"]


def overlay(mosaic: np.ndarray, target: np.ndarray, alpha: float = OVERLAY_ALPHA) -> np.ndarray:
    """``(1 - alpha) * mosaic + alpha * target`` (float32, clipped to [0, 1])."""
    if mosaic.shape != target.shape:
        msg = f"mosaic and target must have the same shape, got {mosaic.shape} and {target.shape}"
        raise ValueError(msg)
    if not 0.0 <= alpha <= 1.0:
        msg = f"alpha must be in [0, 1], got {alpha}"
        raise ValueError(msg)
    blended = (1.0 - alpha) * mosaic.astype(np.float32) + alpha * target.astype(np.float32)
    return np.clip(blended, 0.0, 1.0)
