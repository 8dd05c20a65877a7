"""Hierarchical tile matching (thesis chapter 4.3-4.4, ALGORITHM.md section 4).

For one tile the search runs in three stages, each on fewer photos:

1. **library reduction** (eq 4.7): every photo scores the height of its
   histogram bin (local means over a window about the tile's size) holding the
   tile's mean Y, I, Q and tau; the best ``reduction_coarse`` share is kept;
2. a **pixel-wise pass at 1/16 resolution** (1/4 per side) over every
   translation of the photo against the tile; the best ``reduction_fine``
   share of the library is kept;
3. the same pass at **1/4 resolution** (1/2 per side); the best
   (photo, translation) pairs are returned, best first.

The energy (eq 4.1, 4.3-4.5) is a weighted squared error
``E = sum_n w_n sum_A F M (I_n - T_n)^2`` over Y, I, Q and tau rather than the
thesis's absolute difference: squared errors expand into
``corr(sum_n w_n I_n^2, W) - 2 sum_n w_n corr(I_n, W T_n) + const`` with
``W = F M``, so FFTs score every translation of a batch of photos at once
(measured: 6-140x faster than brute-force absolute differences, and faster
than masked ``cv2.matchTemplate``; see README). Each photo is scaled so its
long side is ``s_roi`` times the (margin-grown) tile's long side (eq 4.6) and
at least covers the tile; translations keep the tile inside the photo, and a
mild centre bias favours central regions of the photo, as the thesis does.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from scipy import fft

from .index import HIST_BINS, HIST_RANGES
from .params import Params
from .store import dequantise

__all__ = [
    "Candidate",
    "MatchTarget",
    "TileJob",
    "library_reduction",
    "match_tile",
    "match_tiles",
    "photo_size",
]

#: Pixels per side of the two matching resolutions relative to the working image.
COARSE_FACTOR = 4
FINE_FACTOR = 2


@dataclass(frozen=True)
class MatchTarget:
    """Target features at the two matching resolutions.

    ``coarse``/``fine``: (h, w, 4) float32 Y, I, Q, tau at 1/4 and 1/2 per side;
    ``edge_coarse``/``edge_fine``: (L, h, w) the edge map F of every level.
    """

    coarse: np.ndarray
    fine: np.ndarray
    edge_coarse: np.ndarray
    edge_fine: np.ndarray


@dataclass(frozen=True)
class TileJob:
    """One tile to match: ``bbox`` (r0, c0, r1, c1) in working pixels (margin-grown,
    clipped), ``mask`` (r1 - r0, c1 - c0) float32 in [0, 1] (the matching mask M),
    and the ``avoid`` photos whose use would be a repeat (for the candidate set)."""

    tile: int
    level: int
    bbox: tuple[int, int, int, int]
    mask: np.ndarray


@dataclass(frozen=True)
class Candidate:
    """A photo placed for a tile: its size (h, w) and top-left offset (r, c) in
    working pixels, and its mean weighted squared error (lower is better)."""

    photo: int
    size: tuple[int, int]
    offset: tuple[int, int]
    energy: float


def photo_size(
    photo_shape: tuple[int, int], bbox_shape: tuple[int, int], s_roi: float
) -> tuple[int, int]:
    """Size of a photo scaled for a tile (eq 4.6): long side ``s_roi * D_T``, and
    large enough to cover the tile's bounding box in both dimensions."""
    ph, pw = photo_shape
    th, tw = bbox_shape
    scale = max(s_roi * max(th, tw) / max(ph, pw), th / ph, tw / pw)
    return max(th, math.ceil(ph * scale - 1e-6)), max(tw, math.ceil(pw * scale - 1e-6))


def _channel_weights(params: Params) -> np.ndarray:
    return np.array([params.w_luminance, params.w_chroma, params.w_chroma, params.w_texture],
                    dtype=np.float32)


def library_reduction(library, tile_mean: np.ndarray, params: Params, *, keep: int) -> np.ndarray:
    """Indices of the ``keep`` photos with the highest bin-height score (eq 4.7).

    ``tile_mean`` is the tile's mean (Y, I, Q, tau). The histogram window used is
    the index's window closest to the tile's share of the scaled photo,
    ``1 / s_roi``. Ties are broken by photo index, so the result is deterministic.
    """
    n = len(library)
    if keep >= n:
        return np.arange(n)
    windows = np.asarray(library.hist_windows, dtype=np.float64)
    window = int(np.argmin(np.abs(windows - 1.0 / params.s_roi)))
    ranges = np.asarray(HIST_RANGES, dtype=np.float32)
    position = (tile_mean - ranges[:, 0]) / (ranges[:, 1] - ranges[:, 0])
    bins = np.clip((position * HIST_BINS).astype(np.int64), 0, HIST_BINS - 1)
    heights = library.hist[:, window, np.arange(4), bins]  # (N, 4)
    weights = _channel_weights(params).astype(np.float64)
    if weights[[0, 1, 2]].sum() == 0 and weights[3] == 0:
        weights = np.ones(4)
    score = heights @ weights
    order = np.lexsort((np.arange(n), -score))
    return np.sort(order[:keep])


def _photo_features(library, photo: int, size: tuple[int, int]) -> np.ndarray:
    """Dequantised (h, w, 4) features of ``photo`` resized to ``size`` from the
    smallest pyramid level at least that large (INTER_LINEAR: microseconds)."""
    shapes = library.pyramid_shapes[photo]
    level = 0
    for lv in range(len(shapes) - 1, -1, -1):
        if shapes[lv][0] >= size[0] and shapes[lv][1] >= size[1]:
            level = lv
            break
    raw = library.features_u8(photo, level)
    resized = cv2.resize(np.ascontiguousarray(raw), (size[1], size[0]),
                         interpolation=cv2.INTER_LINEAR)
    return dequantise(resized)


def _pass_window(bbox: tuple[int, int, int, int], factor: int, limit: tuple[int, int]):
    r0, c0, r1, c1 = bbox
    a0, b0 = r0 // factor, c0 // factor
    a1 = max(a0 + 1, min(limit[0], -(-r1 // factor)))
    b1 = max(b0 + 1, min(limit[1], -(-c1 // factor)))
    return a0, b0, a1, b1


def _score_pass(
    library,
    photos: Sequence[int],
    sizes_work: Sequence[tuple[int, int]],
    target: np.ndarray,
    weight: np.ndarray,
    channel_weights: np.ndarray,
    centre_bias: float,
    factor: int,
    batch: int = 16,
) -> tuple[np.ndarray, np.ndarray]:
    """Best energy and offset (at this pass's resolution) of each photo.

    ``target`` (th, tw, 4) and ``weight`` (th, tw) are the tile window at this
    resolution. Photos are batched into canvases of a common FFT size.
    """
    th, tw = weight.shape
    active = np.flatnonzero(channel_weights > 0)
    wsum = float(weight.sum())
    if wsum <= 0:
        weight = np.ones_like(weight)
        wsum = float(weight.size)
    const = float(sum(channel_weights[n] * (weight * target[..., n] ** 2).sum() for n in active))
    sizes = [(max(th, round(h / factor)), max(tw, round(w / factor))) for h, w in sizes_work]
    order = sorted(range(len(photos)), key=lambda i: (sizes[i][0] > sizes[i][1], sizes[i]))
    best_energy = np.full(len(photos), np.inf)
    best_offset = np.zeros((len(photos), 2), dtype=np.int64)
    for start in range(0, len(order), batch):
        members = order[start:start + batch]
        hc = max(sizes[i][0] for i in members)
        wc = max(sizes[i][1] for i in members)
        fh, fw = fft.next_fast_len(hc, real=True), fft.next_fast_len(wc, real=True)
        stack = np.zeros((len(members), len(active) + 1, fh, fw), dtype=np.float32)
        for j, i in enumerate(members):
            feats = _photo_features(library, photos[i], sizes[i])
            h, w = sizes[i]
            sub = feats[..., active]
            stack[j, :-1, :h, :w] = np.moveaxis(sub, -1, 0)
            stack[j, -1, :h, :w] = (sub ** 2) @ channel_weights[active]
        kernels = np.zeros((len(active) + 1, fh, fw), dtype=np.float32)
        for k, n in enumerate(active):
            kernels[k, :th, :tw] = -2.0 * channel_weights[n] * weight * target[..., n]
        kernels[-1, :th, :tw] = weight
        spectrum = fft.rfft2(stack, axes=(-2, -1))
        kernel_spectrum = np.conj(fft.rfft2(kernels, axes=(-2, -1)))
        corr = fft.irfft2((spectrum * kernel_spectrum).sum(axis=1), s=(fh, fw), axes=(-2, -1))
        for j, i in enumerate(members):
            h, w = sizes[i]
            energy = (corr[j, : h - th + 1, : w - tw + 1] + const) / wsum
            if centre_bias > 0:
                energy = energy * _centre_factor(energy.shape, centre_bias)
            flat = int(np.argmin(energy))
            best_energy[i] = float(energy.flat[flat])
            best_offset[i] = np.unravel_index(flat, energy.shape)
    return best_energy, best_offset


def _centre_factor(shape: tuple[int, int], bias: float) -> np.ndarray:
    """``1 + bias * d^2`` with ``d`` the offset's distance from the centred
    position, normalised to 1 at the farthest corner (central regions favoured)."""
    rows = np.arange(shape[0], dtype=np.float32) - (shape[0] - 1) / 2.0
    cols = np.arange(shape[1], dtype=np.float32) - (shape[1] - 1) / 2.0
    norm = max(1.0, ((shape[0] - 1) / 2.0) ** 2 + ((shape[1] - 1) / 2.0) ** 2)
    return 1.0 + bias * (rows[:, None] ** 2 + cols[None, :] ** 2) / norm


def _window(
    features: np.ndarray, edge: np.ndarray, mask: np.ndarray, box
) -> tuple[np.ndarray, np.ndarray]:
    a0, b0, a1, b1 = box
    target = features[a0:a1, b0:b1]
    m = cv2.resize(mask, (b1 - b0, a1 - a0), interpolation=cv2.INTER_AREA)
    return target, edge[a0:a1, b0:b1] * m


def match_tile(
    job: TileJob,
    target: MatchTarget,
    library,
    params: Params,
    *,
    keep: int = 8,
) -> list[Candidate]:
    """Best ``keep`` placements for one tile, lowest energy first.

    Offsets and sizes are in working pixels; the final translation is found at
    1/2 per side, so it is accurate to about one working pixel... two.
    """
    n = len(library)
    r0, c0, r1, c1 = job.bbox
    bbox_shape = (r1 - r0, c1 - c0)
    channel_weights = _channel_weights(params)
    if not channel_weights.any():
        channel_weights = np.array([1, 0, 0, 0], dtype=np.float32)

    coarse_box = _pass_window(job.bbox, COARSE_FACTOR, target.coarse.shape[:2])
    t_coarse, w_coarse = _window(target.coarse, target.edge_coarse[job.level], job.mask,
                                 coarse_box)
    m_coarse = cv2.resize(job.mask, (t_coarse.shape[1], t_coarse.shape[0]),
                          interpolation=cv2.INTER_AREA)
    msum = max(float(m_coarse.sum()), 1e-6)
    tile_mean = (t_coarse * m_coarse[..., None]).sum(axis=(0, 1)) / msum

    keep_coarse = min(n, params.max_candidates_coarse,
                      max(1, math.ceil(params.reduction_coarse * n)))
    keep_fine = min(keep_coarse, params.max_candidates_fine,
                    max(1, math.ceil(params.reduction_fine * n)))
    photos = library_reduction(library, tile_mean, params, keep=keep_coarse)
    shapes = library.pyramid_shapes[photos, 0]
    sizes = [photo_size((int(h), int(w)), bbox_shape, params.s_roi) for h, w in shapes]

    if keep_fine < len(photos):
        energy, _ = _score_pass(library, photos, sizes, t_coarse, w_coarse, channel_weights,
                                params.centre_bias, COARSE_FACTOR)
        chosen = np.lexsort((np.arange(len(photos)), energy))[:keep_fine]
        photos = photos[chosen]
        sizes = [sizes[i] for i in chosen]

    fine_box = _pass_window(job.bbox, FINE_FACTOR, target.fine.shape[:2])
    t_fine, w_fine = _window(target.fine, target.edge_fine[job.level], job.mask, fine_box)
    energy, offsets = _score_pass(library, photos, sizes, t_fine, w_fine, channel_weights,
                                  params.centre_bias, FINE_FACTOR)
    order = np.lexsort((np.arange(len(photos)), energy))[:keep]
    result = []
    for i in order:
        # The window's top-left at fine resolution, back in working pixels.
        row = fine_box[0] * FINE_FACTOR - int(offsets[i][0]) * FINE_FACTOR
        col = fine_box[1] * FINE_FACTOR - int(offsets[i][1]) * FINE_FACTOR
        h, w = sizes[i]
        # keep the tile's bounding box inside the photo despite rounding
        row = int(np.clip(row, r1 - h, r0))
        col = int(np.clip(col, c1 - w, c0))
        result.append(Candidate(int(photos[i]), (h, w), (row, col), float(energy[i])))
    return result


def match_tiles(
    jobs: Sequence[TileJob],
    target: MatchTarget,
    library,
    params: Params,
    *,
    keep: int = 8,
) -> list[list[Candidate]]:
    """:func:`match_tile` for each job (one process; see ``pipeline`` for two)."""
    return [match_tile(job, target, library, params, keep=keep) for job in jobs]


def select_placements(
    candidates: Sequence[Sequence[Candidate]],
    neighbours: Sequence[Sequence[int]],
    *,
    penalty: float,
    context: Sequence[set[int]] | None = None,
    use_counts: dict[int, int] | None = None,
    adjacent_weight: float = 3.0,
) -> list[Candidate]:
    """Choose one candidate per tile with a repetition penalty (not in the thesis).

    Tiles are assigned in order; a candidate's energy is multiplied by
    ``1 + penalty * (uses + adjacent_weight * adjacent)`` where ``uses`` counts
    the tiles (of this or earlier passes, ``use_counts``) already showing the
    photo and ``adjacent`` is 1 when a neighbouring tile (``neighbours[i]``: indices
    into this pass's tiles) or an existing tile next to it (``context[i]``:
    photo ids) shows it. ``penalty = 0`` takes each tile's best match.
    ``use_counts`` is updated in place with the choices.
    """
    counts = use_counts if use_counts is not None else {}
    chosen: list[Candidate | None] = [None] * len(candidates)
    for i, options in enumerate(candidates):
        if not options:
            msg = f"tile {i} has no candidate placement"
            raise ValueError(msg)
        near = set(context[i]) if context is not None else set()
        near.update(chosen[j].photo for j in neighbours[i] if chosen[j] is not None)
        best, best_cost = options[0], math.inf
        for option in options:
            repeats = counts.get(option.photo, 0) + adjacent_weight * (option.photo in near)
            cost = option.energy * (1.0 + penalty * repeats)
            if cost < best_cost:
                best, best_cost = option, cost
        chosen[i] = best
        counts[best.photo] = counts.get(best.photo, 0) + 1
    return [c for c in chosen if c is not None]
