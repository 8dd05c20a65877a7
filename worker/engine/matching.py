"""Hierarchical tile matching (thesis chapter 4.3-4.4, ALGORITHM.md section 4).

For one tile the search runs in three stages, each on fewer photos:

1. **library reduction** (eq 4.7): every photo scores the height of its
   histogram bin (local means over a window about the tile's size) holding the
   tile's mean Y, I, Q and tau; the best ``reduction_coarse`` share is kept;
2. a **pixel-wise pass at 1/16 resolution** (1/4 per side) over every
   translation of the photo against the tile; the best ``reduction_fine``
   share of the library is kept (for large candidate sets a pass at 1/64,
   1/8 per side, first keeps a third of them, so time grows far less than
   linearly with the library);
3. the same pass at **1/4 resolution** (1/2 per side); the best
   (photo, translation) pairs are returned, best first.

The energy (eq 4.1, 4.3-4.5) is a weighted squared error
``E = sum_n w_n sum_A F M (I_n - T_n)^2`` over Y, I, Q and tau rather than the
thesis's absolute difference: squared errors expand into
``corr(sum_n w_n I_n^2, W) - 2 sum_n w_n corr(I_n, W T_n) + const`` with
``W = F M``, so FFTs score every translation of a batch of photos at once (a prototype on
this machine measured brute-force absolute differences 6-140x slower and
masked ``cv2.matchTemplate`` 1.4-2x slower). Each photo is scaled so its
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

from .content import structure_map
from .descriptors import HIST_BINS, HIST_RANGES
from .library import PhotoLibrary
from .params import Params
from .recognisable import recognition_factor, shown_keypoints
from .recognition import MissingFeaturesError, read_features
from .store import QUANT_OFFSET, QUANT_STEP

__all__ = [
    "Candidate",
    "FeatureCache",
    "channel_weights",
    "content_gain",
    "face_fractions",
    "MatchTarget",
    "TileJob",
    "library_reduction",
    "match_tile",
    "match_tiles",
    "select_placements",
]

#: Pixels per side of the two matching resolutions relative to the working image.
COARSE_FACTOR = 4
FINE_FACTOR = 2
#: A first pixel-wise pass at 1/64 of the pixels (1/8 per side) narrows large
#: candidate sets before the 1/16 pass, where the tile is still this big there.
COARSEST_FACTOR = 8
COARSEST_MIN_WINDOW = 6


@dataclass(frozen=True)
class MatchTarget:
    """Target features at the two matching resolutions.

    ``coarse``/``fine``: (h, w, 4) float32 Y, I, Q, tau at 1/4 and 1/2 per side;
    ``edge_coarse``/``edge_fine``: (L, h, w) the edge map F of every level;
    ``coarsest``/``edge_coarsest`` the same at 1/8 per side (optional).
    """

    coarse: np.ndarray
    fine: np.ndarray
    edge_coarse: np.ndarray
    edge_fine: np.ndarray
    coarsest: np.ndarray | None = None
    edge_coarsest: np.ndarray | None = None


@dataclass(frozen=True)
class TileJob:
    """One tile to match: ``bbox`` (r0, c0, r1, c1) in working pixels (margin-grown,
    clipped), ``mask`` (r1 - r0, c1 - c0) float32 in [0, 1] (the matching mask M),
    and the photos to ``exclude`` (sorted indices: used up under ``max_uses``)."""

    tile: int
    level: int
    bbox: tuple[int, int, int, int]
    mask: np.ndarray
    exclude: tuple[int, ...] = ()


@dataclass(frozen=True)
class Candidate:
    """A photo placed for a tile: its size (h, w) and top-left offset (r, c) in
    working pixels, and its mean weighted squared error (lower is better)."""

    photo: int
    size: tuple[int, int]
    offset: tuple[int, int]
    energy: float


#: Tile sizes are snapped to this geometric step so that tiles of a level share
#: photo sizes and a photo is resized once per size, not once per tile.
SIZE_STEP = 1.08


def _snap(length: int) -> int:
    return max(1, round(SIZE_STEP ** round(math.log(max(length, 1)) / math.log(SIZE_STEP))))


def _fine_size(photo_shape: tuple[int, int], bbox_shape: tuple[int, int], s_roi: float,
               fine_window: tuple[int, int]) -> tuple[int, int]:
    """Photo size at the fine (1/2 per side) resolution: eq 4.6 with the tile's long
    side snapped to :data:`SIZE_STEP`, aspect kept, covering the fine window."""
    ph, pw = photo_shape
    scale = max(s_roi * _snap(max(bbox_shape)) / (FINE_FACTOR * max(ph, pw)),
                fine_window[0] / ph, fine_window[1] / pw)
    return (max(fine_window[0], round(ph * scale)), max(fine_window[1], round(pw * scale)))


def channel_weights(params: Params) -> np.ndarray:
    weights = np.array([params.w_luminance, params.w_chroma, params.w_chroma, params.w_texture],
                       dtype=np.float32)
    return weights if weights.any() else np.array([1, 0, 0, 0], dtype=np.float32)


def library_reduction(library: PhotoLibrary, tile_mean: np.ndarray, params: Params, *, keep: int,
                      exclude: Sequence[int] = ()) -> np.ndarray:
    """Indices of the ``keep`` photos with the highest bin-height score (eq 4.7).

    ``tile_mean`` is the tile's mean (Y, I, Q, tau). The histogram window used is
    the index's window closest to the tile's share of the scaled photo,
    ``1 / s_roi``. Photos in ``exclude`` are never returned. Ties are broken by
    photo index, so the result is deterministic.
    """
    n = len(library)
    allowed = np.ones(n, dtype=bool)
    allowed[np.asarray(exclude, dtype=np.int64)] = False
    if keep >= int(allowed.sum()):
        return np.flatnonzero(allowed)
    windows = np.asarray(library.hist_windows, dtype=np.float64)
    window = int(np.argmin(np.abs(windows - 1.0 / params.s_roi)))
    ranges = np.asarray(HIST_RANGES, dtype=np.float32)
    position = (tile_mean - ranges[:, 0]) / (ranges[:, 1] - ranges[:, 0])
    bins = np.clip((position * HIST_BINS).astype(np.int64), 0, HIST_BINS - 1)
    heights = library.hist[:, window, np.arange(4), bins]  # (N, 4)
    score = heights @ channel_weights(params).astype(np.float64)
    order = np.lexsort((np.arange(n), -score))
    return np.sort(order[allowed[order]][:keep])


class FeatureCache:
    """Photo features resized to a given size, shared by the tiles of a pass.

    :meth:`planes` holds each (photo, size) once, ready for the FFT: the
    channels with a non-zero weight as QUANTISED values in float32 (the affine
    dequantisation is folded into the target and the weights by
    :func:`_score_pass`, which saves a pass over every array), their
    weighted sum of squares and, when the library has content maps
    (:meth:`worker.engine.store.Library.content`), the content in [0, 1].
    ``max_bytes`` bounds the memory (oldest evicted).
    """

    def __init__(self, library: PhotoLibrary, channel_weights: np.ndarray | None = None, *,
                 max_bytes: int = 256 << 20) -> None:
        self.library = library
        weights = np.ones(4, np.float32) if channel_weights is None else channel_weights
        self.active = np.flatnonzero(weights > 0)
        #: weights of the quantised values: (step q - offset - t)^2 = step^2 (q - t')^2
        self.weights = (weights[self.active] * QUANT_STEP[self.active] ** 2).astype(np.float32)
        self.max_bytes = max_bytes
        self.bytes = 0
        self.items: dict[tuple[int, int, int], np.ndarray] = {}
        self.with_content = callable(getattr(library, "content", None))
        self.with_keypoints = callable(getattr(library, "map_path", None))
        self._keypoints: dict[int, np.ndarray | None] = {}

    def keypoints(self, photo: int) -> np.ndarray | None:
        """(n, 2) rows and columns of the SIFT keypoints of ``photo`` stored at index time
        (:class:`~worker.engine.recognition.PhotoFeatures` ``points``, without the sizes
        and angles: 4.8 kB a photo), None without."""
        if photo not in self._keypoints:
            try:
                found = (np.ascontiguousarray(read_features(self.library, photo).points[:, :2])
                         if self.with_keypoints else None)
            except MissingFeaturesError:
                found = None
            self._keypoints[photo] = found
        return self._keypoints[photo]

    def quantised(self, photo: int, size: tuple[int, int]) -> np.ndarray:
        """(h, w, 4) uint8 features of ``photo`` resized to ``size`` from the smallest
        pyramid level at least that large (INTER_LINEAR: microseconds)."""
        shapes = self.library.pyramid_shapes[photo]
        level = 0
        for lv in range(len(shapes) - 1, -1, -1):
            if shapes[lv][0] >= size[0] and shapes[lv][1] >= size[1]:
                level = lv
                break
        raw = self.library.features_u8(photo, level)
        resized = cv2.resize(np.ascontiguousarray(raw), (size[1], size[0]),
                             interpolation=cv2.INTER_LINEAR)
        return resized.reshape(size[0], size[1], 4)

    def values(self, photo: int, size: tuple[int, int]) -> np.ndarray:
        """Dequantised (h, w, 4) Y, I, Q, tau of ``photo`` at ``size``."""
        return self.quantised(photo, size).astype(np.float32) * QUANT_STEP - QUANT_OFFSET

    def content(self, photo: int, size: tuple[int, int]) -> np.ndarray:
        """(h, w) float32 content map of ``photo`` in [0, 1] resized to ``size``."""
        stored = self.library.content(photo)
        resized = cv2.resize(stored, (size[1], size[0]), interpolation=cv2.INTER_LINEAR)
        return resized.astype(np.float32) * np.float32(1.0 / 255.0)

    def planes(self, photo: int, size: tuple[int, int]) -> np.ndarray:
        """(C + 1 [+ 1], h, w) float32: the active quantised channels, ``sum_n w_n q_n^2``
        and, with content maps, the content."""
        key = (photo, size[0], size[1])
        found = self.items.get(key)
        if found is not None:
            return found
        channels = self.quantised(photo, size)[..., self.active].astype(np.float32)
        c = len(self.active)
        planes = np.empty((c + 1 + self.with_content, size[0], size[1]), np.float32)
        planes[:c] = channels.transpose(2, 0, 1)
        planes[c] = (channels * channels) @ self.weights
        if self.with_content:
            planes[c + 1] = self.content(photo, size)
        while self.items and self.bytes + planes.nbytes > self.max_bytes:
            evicted = self.items.pop(next(iter(self.items)))
            self.bytes -= evicted.nbytes
        self.items[key] = planes
        self.bytes += planes.nbytes
        return planes


def _pass_window(bbox: tuple[int, int, int, int], factor: int, limit: tuple[int, int]):
    r0, c0, r1, c1 = bbox
    a0, b0 = r0 // factor, c0 // factor
    a1 = max(a0 + 1, min(limit[0], -(-r1 // factor)))
    b1 = max(b0 + 1, min(limit[1], -(-c1 // factor)))
    return a0, b0, a1, b1


def _centre_factor(valid: np.ndarray, origin: np.ndarray, shape: tuple[int, int],
                   bias: float) -> np.ndarray:
    """``1 + bias * d^2`` per candidate, with ``d`` the offset's distance from the
    centred offset normalised to 1 at the farthest valid corner (central regions
    of each photo favoured, as in the thesis). ``valid`` (B, 2): the photo's
    number of valid offsets; ``origin`` (B, 2): offset of this search's (0, 0)."""
    rows = np.arange(shape[0], dtype=np.float32)[None, :, None]
    cols = np.arange(shape[1], dtype=np.float32)[None, None, :]
    centre = (valid.astype(np.float32) - 1.0) / 2.0 - origin.astype(np.float32)
    norm = np.maximum(1.0, (((valid - 1.0) / 2.0) ** 2).sum(axis=1))[:, None, None]
    dist = (rows - centre[:, 0, None, None]) ** 2 + (cols - centre[:, 1, None, None]) ** 2
    return 1.0 + bias * dist / norm


def _score_pass(
    cache: FeatureCache,
    photos: np.ndarray,
    sizes: Sequence[tuple[int, int]],
    target: np.ndarray,
    weight: np.ndarray,
    centre_bias: float,
    *,
    regions: np.ndarray | None = None,
    content: tuple[np.ndarray, float] | None = None,
    batch: int = 32,
) -> tuple[np.ndarray, np.ndarray]:
    """Best energy and offset (window position inside the photo) of each photo.

    ``target`` (th, tw, 4) and ``weight`` (th, tw) ``= F M`` are the tile window at
    this pass's resolution, ``sizes`` the photos' sizes there (each at least the
    window). ``regions`` (B, 4) optionally limits the search to the part
    ``(r0, c0, r1, c1)`` of each photo. Photos of one orientation share a
    zero-padded canvas: one batched real FFT of their channels and of
    ``sum_n w_n I_n^2`` gives the energy of every translation; offsets where the
    window leaves a photo (or its region) are excluded.

    ``content = (mask, gain)`` adds the content term ``gain * (1 - mean_mask(K))``
    (:func:`content_gain`) to the energy, ``K`` the photo's content map: the
    same FFT correlates it with the tile's mask.
    """
    th, tw = weight.shape
    window, weight, wsum, const = _quantised_window(cache, target, weight)
    best_energy = np.full(len(photos), np.inf)
    best_offset = np.zeros((len(photos), 2), dtype=np.int64)
    full = np.asarray(sizes, dtype=np.int64).reshape(len(sizes), 2)
    if regions is None:
        regions = np.concatenate([np.zeros_like(full), full], axis=1)
    origin = regions[:, :2]
    size_array = regions[:, 2:] - regions[:, :2]
    portrait = size_array[:, 0] > size_array[:, 1]
    spectra: dict[tuple[int, int], np.ndarray] = {}
    for orientation in (False, True):
        members = np.flatnonzero(portrait == orientation)
        for start in range(0, len(members), batch):
            chunk = members[start:start + batch]
            hc, wc = size_array[chunk].max(axis=0)
            canvas = (fft.next_fast_len(int(hc), real=True), fft.next_fast_len(int(wc), real=True))
            stack = _photo_stack(cache, photos[chunk], full[chunk], regions[chunk], canvas)
            kernel_spectrum = spectra.get(canvas)
            if kernel_spectrum is None:
                # the tile's kernels depend on the canvas size only: once per size
                kernel_spectrum = spectra[canvas] = _kernel_spectrum(
                    cache, window, weight, wsum, content, canvas)
            out_shape = (int(hc) - th + 1, int(wc) - tw + 1)
            energy = _translation_energy(stack, kernel_spectrum, canvas, out_shape, const, wsum)
            if content is not None and cache.with_content:
                energy += content[1]  # E + gain (1 - mean K) >= 0, for the centre factor
            if centre_bias:
                energy = energy * _centre_factor(full[chunk] - (th - 1, tw - 1), origin[chunk],
                                                 out_shape, centre_bias)
            valid = size_array[chunk] - (th - 1, tw - 1)
            best_energy[chunk], rows, cols = _best_translation(energy, valid)
            best_offset[chunk, 0] = rows + origin[chunk, 0]
            best_offset[chunk, 1] = cols + origin[chunk, 1]
    return best_energy, best_offset


def _quantised_window(
    cache: FeatureCache, target: np.ndarray, weight: np.ndarray
) -> tuple[np.ndarray, np.ndarray, float, float]:
    """The tile window in quantised units and the constant term of the energy (eq 4.3-4.5).

    ``(step q - offset - t) = step (q - (t + offset) / step)``, so the target is moved to
    the photos' quantised scale once instead of dequantising every photo. Returns the
    ``(th, tw, C)`` window of the active channels, the weight ``W = F M`` (all ones if it
    has no mass), its sum and ``sum_n w_n sum W T_n^2``.
    """
    active, cw = cache.active, cache.weights
    wsum = float(weight.sum())
    if wsum <= 0:
        weight = np.ones_like(weight)
        wsum = float(weight.size)
    window = (target[..., active] + QUANT_OFFSET[active]) / QUANT_STEP[active]
    const = float((weight[..., None] * window ** 2 * cw).sum())
    return window, weight, wsum, const


def _photo_stack(
    cache: FeatureCache,
    photos: np.ndarray,
    full: np.ndarray,
    regions: np.ndarray,
    canvas: tuple[int, int],
) -> np.ndarray:
    """``(B, C + 1 [+ 1], fh, fw)`` float32: each photo's planes (:meth:`FeatureCache.planes`
    at its size ``full``), cut to its region, at the top-left of a zero-padded canvas for
    the FFT correlation of eq 4.3-4.5."""
    planes_n = len(cache.active) + 1 + cache.with_content
    stack = np.zeros((len(photos), planes_n, canvas[0], canvas[1]), dtype=np.float32)
    for j in range(len(photos)):
        r0, c0, r1, c1 = regions[j]
        planes = cache.planes(int(photos[j]), (int(full[j, 0]), int(full[j, 1])))
        stack[j, :, :r1 - r0, :c1 - c0] = planes[:, r0:r1, c0:c1]
    return stack


def _kernel_spectrum(
    cache: FeatureCache,
    window: np.ndarray,
    weight: np.ndarray,
    wsum: float,
    content: tuple[np.ndarray, float] | None,
    canvas: tuple[int, int],
) -> np.ndarray:
    """Conjugate spectrum of the tile's kernels on a canvas (eq 4.3-4.5 expanded).

    ``E = corr(sum_n w_n I_n^2, W) - 2 sum_n w_n corr(I_n, W T_n) + const``: one kernel
    ``-2 w_n W T_n`` per active channel, ``W`` for the sum of squares and, with content
    maps, ``-gain sum(W) M / sum(M)`` for the content term.
    """
    th, tw = weight.shape
    active, cw = cache.active, cache.weights
    planes_n = len(active) + 1 + cache.with_content
    kernels = np.zeros((planes_n, canvas[0], canvas[1]), dtype=np.float32)
    kernels[:len(active), :th, :tw] = np.moveaxis(-2.0 * cw * weight[..., None] * window, -1, 0)
    kernels[len(active), :th, :tw] = weight
    if content is not None and cache.with_content:
        mask, gain = content
        kernels[-1, :th, :tw] = -gain * wsum * mask / max(float(mask.sum()), 1e-6)
    return np.conj(fft.rfft2(kernels, axes=(-2, -1)))


def _translation_energy(
    stack: np.ndarray,
    kernel_spectrum: np.ndarray,
    canvas: tuple[int, int],
    out_shape: tuple[int, int],
    const: float,
    wsum: float,
) -> np.ndarray:
    """``(B, oh, ow)`` mean weighted squared error (eq 4.3-4.5) of every translation of
    every photo of ``stack``: one batched real FFT, summed over the planes."""
    spectrum = fft.rfft2(stack, axes=(-2, -1))
    corr = fft.irfft2(np.einsum("bcij,cij->bij", spectrum, kernel_spectrum),
                      s=canvas, axes=(-2, -1))
    return (corr[:, : out_shape[0], : out_shape[1]] + const) / wsum


def _best_translation(
    energy: np.ndarray, valid: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per photo the least energy (eq 4.1) over the ``valid`` (B, 2) offsets, where the
    window stays inside the photo, and its row and column (``energy`` is overwritten)."""
    out_shape = energy.shape[1:]
    outside = ((np.arange(out_shape[0])[None, :, None] >= valid[:, 0, None, None])
               | (np.arange(out_shape[1])[None, None, :] >= valid[:, 1, None, None]))
    energy[outside] = np.inf
    flat = energy.reshape(len(energy), -1)
    arg = np.argmin(flat, axis=1)
    rows, cols = np.unravel_index(arg, out_shape)
    return flat[np.arange(len(energy)), arg], rows, cols


def _window(
    features: np.ndarray, edge: np.ndarray, mask: np.ndarray, box
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    a0, b0, a1, b1 = box
    m = cv2.resize(mask, (b1 - b0, a1 - a0), interpolation=cv2.INTER_AREA)
    return features[a0:a1, b0:b1], edge[a0:a1, b0:b1] * m, m


def _fine_regions(coarse_offsets: np.ndarray, coarse_box, fine_box,
                  fine_sizes: Sequence[tuple[int, int]], fine_window: tuple[int, int],
                  radius: int) -> np.ndarray:
    """Per photo, the part of it searched at 1/2 per side: the window's position
    predicted from the coarse pass, plus and minus ``radius`` fine pixels."""
    scale = COARSE_FACTOR // FINE_FACTOR
    sizes = np.asarray(fine_sizes, dtype=np.int64).reshape(-1, 2)
    # the photo's top-left in fine pixels, from the coarse match
    top_left = np.array(coarse_box[:2]) * scale - coarse_offsets * scale
    predicted = np.array(fine_box[:2]) - top_left
    window = np.array(fine_window)
    lo = np.clip(predicted - radius, 0, sizes - window)
    hi = np.clip(predicted + radius, 0, sizes - window) + window
    return np.concatenate([lo, hi], axis=1)


def match_tile(
    job: TileJob,
    target: MatchTarget,
    library: PhotoLibrary,
    params: Params,
    *,
    keep: int = 8,
    cache: FeatureCache | None = None,
) -> list[Candidate]:
    """Best ``keep`` placements for one tile, lowest energy first.

    Sizes and offsets are in working pixels; the translation is chosen at 1/2
    per side, so it is exact to two working pixels. The photos in ``job.exclude``
    are left out from the library reduction on (the shares of the library each
    stage keeps stay those of the whole library).
    """
    cache = cache or FeatureCache(library, channel_weights(params))
    n = len(library)
    available = n - len(set(job.exclude))
    if available < 1:
        msg = f"tile {job.tile}: every photo of the library is excluded"
        raise ValueError(msg)
    r0, c0, r1, c1 = job.bbox
    bbox_shape = (r1 - r0, c1 - c0)

    coarse_box = _pass_window(job.bbox, COARSE_FACTOR, target.coarse.shape[:2])
    t_coarse, w_coarse, m_coarse = _window(target.coarse, target.edge_coarse[job.level],
                                           job.mask, coarse_box)
    tile_mean = (t_coarse * m_coarse[..., None]).sum(axis=(0, 1)) / max(float(m_coarse.sum()),
                                                                        1e-6)
    keep_coarse, keep_fine = _stage_keeps(params, n, available, job.level)
    photos = library_reduction(library, tile_mean, params, keep=keep_coarse,
                               exclude=job.exclude)
    fine_box = _pass_window(job.bbox, FINE_FACTOR, target.fine.shape[:2])
    fine_window = (fine_box[2] - fine_box[0], fine_box[3] - fine_box[1])
    t_fine, w_fine, m_fine = _window(target.fine, target.edge_fine[job.level], job.mask,
                                     fine_box)
    gain = (content_gain(params, t_fine[..., 0], m_fine, level=job.level)
            if cache.with_content else 0.0)
    shapes = library.pyramid_shapes[photos, 0]
    fine_sizes = [_fine_size((int(h), int(w)), bbox_shape, params.s_roi, fine_window)
                  for h, w in shapes]

    keep_mid = max(2 * keep_fine, math.ceil(len(photos) / 3))
    if target.coarsest is not None and keep_mid < len(photos):
        photos, fine_sizes = _coarsest_pass(job, target, cache, photos, fine_sizes,
                                            keep=keep_mid, gain=gain,
                                            centre_bias=params.centre_bias)
    coarse_offsets = None
    if keep_fine < len(photos):
        coarse_sizes = [(max(t_coarse.shape[0], round(h / 2)),
                         max(t_coarse.shape[1], round(w / 2))) for h, w in fine_sizes]
        energy, coarse_offsets = _score_pass(cache, photos, coarse_sizes, t_coarse, w_coarse,
                                             params.centre_bias,
                                             content=_content(m_coarse, gain))
        chosen = _lowest(energy, keep_fine)
        photos = photos[chosen]
        fine_sizes = [fine_sizes[i] for i in chosen]
        coarse_offsets = coarse_offsets[chosen]

    regions = None
    if coarse_offsets is not None and params.fine_radius > 0:
        regions = _fine_regions(coarse_offsets, coarse_box, fine_box, fine_sizes, fine_window,
                                params.fine_radius)
    energy, offsets = _score_pass(cache, photos, fine_sizes, t_fine, w_fine, params.centre_bias,
                                  regions=regions, content=_content(m_fine, gain))
    result = _candidates(photos, fine_sizes, fine_box, offsets, energy)
    result = _rescored(result, job, library, cache, params, gain)
    result.sort(key=lambda c: c.energy)  # stable: ties keep the photo order
    return result[:keep]


def _stage_keeps(params: Params, n: int, available: int, level: int) -> tuple[int, int]:
    """How many photos the library reduction (eq 4.7) and the 1/16 pass keep for a tile of
    ``level`` (thesis 4.4): the ``reduction_coarse`` and ``reduction_fine`` shares of the
    ``n`` photos, capped; smaller tiles carry less information, so each level searches a
    smaller share (``candidate_decay``)."""
    cap = max(params.max_candidates_fine,
              round(params.max_candidates_coarse * params.candidate_decay ** level))
    keep_coarse = min(available, cap, max(1, math.ceil(params.reduction_coarse * n)))
    keep_fine = min(keep_coarse, params.max_candidates_fine,
                    max(1, math.ceil(params.reduction_fine * n)))
    return keep_coarse, keep_fine


def _lowest(energy: np.ndarray, keep: int) -> np.ndarray:
    """Sorted indices of the ``keep`` lowest energies (eq 4.1), ties broken by index."""
    return np.sort(np.lexsort((np.arange(len(energy)), energy))[:keep])


def _coarsest_pass(
    job: TileJob,
    target: MatchTarget,
    cache: FeatureCache,
    photos: np.ndarray,
    fine_sizes: list[tuple[int, int]],
    *,
    keep: int,
    gain: float,
    centre_bias: float,
) -> tuple[np.ndarray, list[tuple[int, int]]]:
    """The first pixel-wise pass, at 1/64 of the pixels (thesis 4.4, energy eq 4.1): the
    ``keep`` best photos and their fine sizes, or all of them where the tile is smaller
    than :data:`COARSEST_MIN_WINDOW` at that scale."""
    box = _pass_window(job.bbox, COARSEST_FACTOR, target.coarsest.shape[:2])
    if min(box[2] - box[0], box[3] - box[1]) < COARSEST_MIN_WINDOW:
        return photos, fine_sizes
    t_first, w_first, m_first = _window(target.coarsest, target.edge_coarsest[job.level],
                                        job.mask, box)
    step = COARSEST_FACTOR // FINE_FACTOR
    th, tw = t_first.shape[:2]
    sizes = [(max(th, round(h / step)), max(tw, round(w / step))) for h, w in fine_sizes]
    energy, _ = _score_pass(cache, photos, sizes, t_first, w_first, centre_bias,
                            content=_content(m_first, gain))
    chosen = _lowest(energy, keep)
    return photos[chosen], [fine_sizes[i] for i in chosen]


def _candidates(
    photos: np.ndarray,
    fine_sizes: Sequence[tuple[int, int]],
    fine_box: tuple[int, int, int, int],
    offsets: np.ndarray,
    energy: np.ndarray,
) -> list[Candidate]:
    """The placements of the 1/4 pass (thesis 4.4) in working pixels: each photo's size and
    top-left, the window's top-left minus its position in the photo."""
    result = []
    for i in range(len(photos)):
        h, w = (v * FINE_FACTOR for v in fine_sizes[i])
        row = (fine_box[0] - int(offsets[i][0])) * FINE_FACTOR
        col = (fine_box[1] - int(offsets[i][1])) * FINE_FACTOR
        result.append(Candidate(int(photos[i]), (h, w), (row, col), float(energy[i])))
    return result


def _rescored(
    result: list[Candidate],
    job: TileJob,
    library: PhotoLibrary,
    cache: FeatureCache,
    params: Params,
    gain: float,
) -> list[Candidate]:
    """The energies (eq 4.1) adjusted for discernibility, unsorted: multiplied by the
    recognisable-keypoint factor (``w_recognisable``, :func:`_recognisable`) and raised for
    faces the tile cuts (``face_penalty``, :func:`_face_cut`; objects cut by tile boundaries
    are a weakness the thesis names, ALGORITHM.md 9)."""
    if params.w_recognisable > 0:
        result = [_recognisable(c, job, cache.keypoints(c.photo), params.w_recognisable)
                  for c in result]
    if callable(getattr(library, "faces", None)) and params.face_penalty > 0:
        result = [_face_cut(c, job, library.faces(c.photo), params.face_penalty, gain)
                  for c in result]
    return result


#: Energy scale of the content term: a crop showing the most content gains
#: ``w_content * CONTENT_SCALE`` over one showing none (a mean squared error
#: of 0.01 is an RMS difference of 0.1 in Y).
CONTENT_SCALE = 0.01


#: Share of the content term kept over a flat part of the target (a clear sky): there a
#: flat crop is what accuracy asks for, and the colour correction cannot add structure.
CONTENT_FLOOR = 0.35
#: The same share for the first level's tiles: the big tiles are the collage's point, and
#: a big tile cut from a flat photo shows nothing up close (balanced, dev set: level-0
#: tiles recognised 84% -> 87% of their area, discernible area 82% -> 84%, for 0.37 dB).
LEVEL0_CONTENT_FLOOR = 0.7


def content_gain(params: Params, target_y: np.ndarray | None = None,
                 mask: np.ndarray | None = None, *, level: int = 1) -> float:
    """Weight of the content term in the match energy (issue 14, not in the thesis):
    ``E' = E + gain (1 - mean_M(K))``, ``K`` the photo's content map over the tile's
    mask ``M``: among crops that match about as well, the one that keeps the photo's
    subject wins, and a flat corner loses.

    ``gain = w_content * CONTENT_SCALE * (f + (1 - f) s)`` with ``s`` the target's own
    structure under the mask (:func:`worker.engine.content.structure_map` of its
    luminance ``target_y``; 1 when not given) and ``f`` = :data:`CONTENT_FLOOR`
    (:data:`LEVEL0_CONTENT_FLOOR` for the tiles of ``level`` 0): flat crops are penalised
    most where the target is not flat, and the first level's big tiles everywhere more."""
    gain = float(params.w_content) * CONTENT_SCALE
    if target_y is None or mask is None or gain == 0 or not target_y.size:
        return gain
    weight = float(mask.sum())
    structure = float((structure_map(target_y) * mask).sum()) / weight if weight > 0 else 1.0
    floor = LEVEL0_CONTENT_FLOOR if level == 0 else CONTENT_FLOOR
    return gain * (floor + (1.0 - floor) * structure)


def _content(mask: np.ndarray, gain: float) -> tuple[np.ndarray, float] | None:
    return (mask, gain) if gain > 0 else None


def face_fractions(candidate: Candidate, bbox: tuple[int, int, int, int], mask: np.ndarray,
                   faces: np.ndarray) -> np.ndarray:
    """Share of each face of the candidate's photo inside the tile (its mask > 0.5).

    ``faces`` (K, 4): boxes in fractions of the photo (:meth:`Library.faces`);
    ``bbox``/``mask``: the tile's box and matching mask in working pixels.
    A face outside the placed photo's overlap with the box counts as outside.
    """
    if not len(faces):
        return np.zeros(0)
    h, w = candidate.size
    r0, c0 = bbox[:2]
    inside = mask > 0.5
    shares = np.zeros(len(faces))
    for k, (f0, g0, f1, g1) in enumerate(np.asarray(faces, float)):
        # the face box in the tile's box coordinates
        a0, a1 = round(candidate.offset[0] + f0 * h - r0), round(candidate.offset[0] + f1 * h - r0)
        b0, b1 = round(candidate.offset[1] + g0 * w - c0), round(candidate.offset[1] + g1 * w - c0)
        area = max(1, (a1 - a0) * (b1 - b0))
        a0, b0 = max(a0, 0), max(b0, 0)
        a1, b1 = min(a1, inside.shape[0]), min(b1, inside.shape[1])
        if a1 > a0 and b1 > b0:
            shares[k] = float(inside[a0:a1, b0:b1].sum()) / area
    return shares


def _recognisable(candidate: Candidate, job: TileJob, points: np.ndarray | None,
                  weight: float) -> Candidate:
    """The candidate with its energy multiplied by
    :func:`~worker.engine.recognisable.recognition_factor` of the stored keypoints of its
    photo that the tile shows (unchanged for a photo without stored keypoints)."""
    if points is None:
        return candidate
    shown = shown_keypoints(points, candidate.size, candidate.offset, job.bbox, job.mask)
    factor = recognition_factor(shown, weight)
    if factor == 1.0:
        return candidate
    return Candidate(candidate.photo, candidate.size, candidate.offset, candidate.energy * factor)


def _face_cut(candidate: Candidate, job: TileJob, faces: np.ndarray, penalty: float,
              gain: float) -> Candidate:
    """The candidate with its energy raised for every face of its photo that the tile
    cuts (between 5% and 90% of it inside): faces whole or not at all (issue 14)."""
    shares = face_fractions(candidate, job.bbox, job.mask, faces)
    cut = float(np.sum((shares > 0.05) & (shares < 0.9)))
    if not cut:
        return candidate
    extra = penalty * cut * max(gain, CONTENT_SCALE)
    return Candidate(candidate.photo, candidate.size, candidate.offset,
                     candidate.energy * (1.0 + penalty * cut) + extra)


def match_tiles(
    jobs: Sequence[TileJob],
    target: MatchTarget,
    library: PhotoLibrary,
    params: Params,
    *,
    keep: int = 8,
    cache: FeatureCache | None = None,
) -> list[list[Candidate]]:
    """:func:`match_tile` for each job, sharing one :class:`FeatureCache`."""
    cache = cache or FeatureCache(library, channel_weights(params))
    return [match_tile(job, target, library, params, keep=keep, cache=cache) for job in jobs]


def select_placements(
    candidates: Sequence[Sequence[Candidate]],
    neighbours: Sequence[Sequence[int]],
    *,
    penalty: float,
    context: Sequence[set[int]] | None = None,
    use_counts: dict[int, int] | None = None,
    adjacent_weight: float = 3.0,
    max_uses: int = 0,
) -> list[Candidate | None]:
    """Choose one candidate per tile with a repetition penalty (not in the thesis).

    Tiles are assigned in order; a candidate's energy is multiplied by
    ``1 + penalty * (uses + adjacent_weight * adjacent)`` where ``uses`` counts
    the tiles (of this or earlier passes, ``use_counts``) already showing the
    photo and ``adjacent`` is 1 when a neighbouring tile (``neighbours[i]``: indices
    into this pass's tiles) or an existing tile next to it (``context[i]``:
    photo ids) shows it. ``penalty = 0`` takes each tile's best match.
    With ``max_uses > 0`` a photo already placed ``max_uses`` times is never
    chosen, and a tile whose candidates are all used up gets None (match it
    again without them); without a limit every tile gets a candidate.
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
        best, best_cost = None, math.inf
        for option in options:
            uses = counts.get(option.photo, 0)
            if max_uses and uses >= max_uses:
                continue
            repeats = uses + adjacent_weight * (option.photo in near)
            cost = option.energy * (1.0 + penalty * repeats)
            if best is None or cost < best_cost:
                best, best_cost = option, cost
        chosen[i] = best
        if best is not None:
            counts[best.photo] = counts.get(best.photo, 0) + 1
    return chosen
