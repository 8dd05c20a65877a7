"""Library preprocessing: per-photo descriptors and the incremental index (ALGORITHM.md section 2).

Each photo is decoded once and reduced to what matching needs, so a collage
never re-reads the full-size photos (thesis chapters 4.4, 7.1):

- a pyramid of Y, I, Q and texture contrast ``tau`` (eq 3.1, one iteration,
  radius :data:`TAU_RADIUS`) at long sides :data:`PYRAMID_SIDES`, quantised to
  uint8 (:func:`worker.engine.store.quantise`);
- 8-bin histograms of local means of Y, I, Q, tau over windows of
  :data:`HIST_WINDOWS` of the long side (on the smallest level), the data of
  the library reduction of matching (eq 4.7: an image scores the height of
  its bin containing the tile's mean);
- a thumbnail JPEG for the UI and a preview JPEG used for compositing.

:func:`update_index` keeps a store (:mod:`worker.engine.store`) in step with a
set of files and reports what it does as :data:`IndexEvent` values; it never
prints.
"""

from __future__ import annotations

import hashlib
import os
import time
from collections import deque
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from concurrent.futures import Executor, Future, ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal, TypeVar

import cv2
import numpy as np

from worker.engine.color import IQ_BOUND, rgb_to_yiq
from worker.engine.features import texture_contrast
from worker.engine.io import (
    DEFAULT_MAX_PIXELS,
    ImageDecodeError,
    atomic_write_bytes,
    decode_image,
    encode_jpeg,
    is_image_name,
    to_uint8,
)
from worker.engine.parallel import process_pool
from worker.engine.store import (
    TAU_GAIN,
    PhotoRecord,
    StoreWriter,
    dequantise,
    photo_file,
    quantise,
)

__all__ = [
    "HIST_BINS",
    "HIST_RANGES",
    "HIST_WINDOWS",
    "PREVIEW_SIDE",
    "PYRAMID_SIDES",
    "TAU_GAIN",
    "TAU_RADIUS",
    "THUMB_SIDE",
    "FileDuplicate",
    "FileRejected",
    "IndexEvent",
    "IndexFinished",
    "IndexProgress",
    "IndexStarted",
    "IndexSummary",
    "PhotoDescriptor",
    "describe_file",
    "describe_image",
    "dequantise",
    "feature_channels",
    "find_images",
    "index_folder",
    "local_mean_histograms",
    "pyramid",
    "quantise",
    "resize_long_side",
    "scaled_shape",
    "update_index",
]

#: Long sides of the stored pyramid levels (largest first); aspect ratio kept.
PYRAMID_SIDES: tuple[int, ...] = (256, 128, 64)
#: Window sides of the local-mean histograms, as fractions of the long side.
HIST_WINDOWS: tuple[float, ...] = (0.75, 0.5, 0.33, 0.25)
HIST_BINS = 8
#: Fixed histogram ranges of Y, I, Q, tau.
HIST_RANGES: tuple[tuple[float, float], ...] = (
    (0.0, 1.0),
    (-IQ_BOUND, IQ_BOUND),
    (-IQ_BOUND, IQ_BOUND),
    (0.0, 1.0 / TAU_GAIN),
)
#: Median radius of the texture contrast at every pyramid level.
TAU_RADIUS = 2
THUMB_SIDE, THUMB_QUALITY = 256, 85
PREVIEW_SIDE, PREVIEW_QUALITY = 768, 90
# Decode JPEGs just large enough for the largest thing made from them.
_DECODE_SIDE = max(PREVIEW_SIDE, THUMB_SIDE, *PYRAMID_SIDES)

_HIST_LO = np.array([lo for lo, _ in HIST_RANGES], dtype=np.float32)
_HIST_SCALE = np.array([HIST_BINS / (hi - lo) for lo, hi in HIST_RANGES], dtype=np.float32)


# --------------------------------------------------------------------------- descriptors


@dataclass(frozen=True, slots=True, eq=False)
class PhotoDescriptor:
    """Everything stored about one photo.

    Attributes
    ----------
    pyramid : tuple of (h, w, 4) uint8 ndarray
        Quantised Y, I, Q, tau at each of :data:`PYRAMID_SIDES`.
    hist : (W, 4, 8) float32 ndarray
        Local-mean histograms, each summing to 1.
    thumbnail, preview : bytes
        JPEG files.
    height, width : int
        Upright size of the original.
    """

    pyramid: tuple[np.ndarray, ...]
    hist: np.ndarray
    thumbnail: bytes
    preview: bytes
    height: int
    width: int


def scaled_shape(height: int, width: int, long_side: int) -> tuple[int, int]:
    """``(rows, cols)`` of an image scaled so its long side is ``long_side``, aspect kept."""
    if height < 1 or width < 1 or long_side < 1:
        msg = f"sizes must be >= 1, got {height}x{width} -> {long_side}"
        raise ValueError(msg)
    scale = long_side / max(height, width)
    if height >= width:
        return long_side, max(1, round(width * scale))
    return max(1, round(height * scale)), long_side


def resize_long_side(image: np.ndarray, long_side: int, *, enlarge: bool = True) -> np.ndarray:
    """Resize ``(M, N[, C])`` so its long side is ``long_side`` (the input if it already is).

    Shrinks by 2x or more with area averaging (``INTER_AREA``, the pyramid's
    2x steps), by less than 2x bilinearly (``INTER_LINEAR``: for factors below
    2 it is as close to a one-step area reduction from the original as a
    second area pass, and 5x faster than OpenCV's fractional area path); enlarges
    bicubically (``INTER_CUBIC``, clipped to [0, 1] for float input) unless
    ``enlarge`` is False, in which case a smaller image is returned as is.
    """
    height, width = image.shape[:2]
    shape = scaled_shape(height, width, long_side)
    if shape == (height, width) or (not enlarge and long_side >= max(height, width)):
        return image
    factor = max(height, width) / long_side
    if factor >= 2:
        return cv2.resize(image, shape[::-1], interpolation=cv2.INTER_AREA)
    if factor > 1:
        return cv2.resize(image, shape[::-1], interpolation=cv2.INTER_LINEAR)
    enlarged = cv2.resize(image, shape[::-1], interpolation=cv2.INTER_CUBIC)
    if np.issubdtype(enlarged.dtype, np.floating):
        np.clip(enlarged, 0.0, 1.0, out=enlarged)
    return enlarged


def feature_channels(rgb: np.ndarray, *, radius: int = TAU_RADIUS) -> np.ndarray:
    """``(M, N, 3)`` RGB in [0, 1] -> ``(M, N, 4)`` float32 Y, I, Q, tau_r(Y) (eq 3.1)."""
    yiq = rgb_to_yiq(rgb)
    tau = texture_contrast(yiq[:, :, 0], radius)
    return np.concatenate([yiq, tau[:, :, None]], axis=2)


def pyramid(rgb: np.ndarray, sides: Sequence[int] = PYRAMID_SIDES) -> list[np.ndarray]:
    """Float32 ``(h, w, 4)`` feature levels of RGB (float [0, 1] or uint8) at each long side.

    Levels are ordered like ``sides`` (largest first). The first level is
    resized from ``rgb``, each next from the level above (area averaging; an
    original smaller than the first side is enlarged bicubically, so every
    photo has every level).
    """
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.size == 0:
        msg = f"expected a non-empty (M, N, 3) RGB image, got shape {rgb.shape}"
        raise ValueError(msg)
    if list(sides) != sorted(sides, reverse=True) or not sides:
        msg = f"pyramid sides must be decreasing, got {list(sides)}"
        raise ValueError(msg)
    levels = []
    if rgb.dtype == np.uint8:
        level_rgb = rgb.astype(np.float32) * np.float32(1.0 / 255.0)
    else:
        level_rgb = np.ascontiguousarray(rgb, dtype=np.float32)
    for side in sides:
        level_rgb = resize_long_side(level_rgb, side)
        levels.append(feature_channels(level_rgb))
    return levels


def local_mean_histograms(
    features: np.ndarray,
    windows: Sequence[float] = HIST_WINDOWS,
    *,
    bins: int = HIST_BINS,
) -> np.ndarray:
    """Histograms of local means of each channel, one per window size (thesis eq 4.7).

    For each fraction ``f`` of ``windows`` the channels are box-filtered with
    a square window of side ``round(f * long side)`` (clamped to the image's
    sides) and the means at every window position lying fully inside the
    image are binned into ``bins`` bins over the fixed :data:`HIST_RANGES`
    (out-of-range means go to the end bins).

    Parameters
    ----------
    features : (h, w, 4) float ndarray
        Y, I, Q, tau.

    Returns
    -------
    (len(windows), 4, bins) float32 ndarray
        Each histogram sums to 1.
    """
    if features.ndim != 3 or features.shape[2] != len(HIST_RANGES) or features.size == 0:
        msg = f"expected non-empty (h, w, 4) Y, I, Q, tau features, got shape {features.shape}"
        raise ValueError(msg)
    if not all(0 < w <= 1 for w in windows):
        msg = f"window fractions must be in (0, 1], got {list(windows)}"
        raise ValueError(msg)
    features = np.ascontiguousarray(features, dtype=np.float32)
    height, width = features.shape[:2]
    long_side = max(height, width)
    channel_offset = np.arange(len(HIST_RANGES)) * bins
    scale = _HIST_SCALE * np.float32(bins / HIST_BINS)
    out = np.empty((len(windows), len(HIST_RANGES), bins), dtype=np.float32)
    for k, fraction in enumerate(windows):
        side = max(1, round(fraction * long_side))
        kh, kw = min(side, height), min(side, width)
        means = cv2.blur(features, (kw, kh), borderType=cv2.BORDER_REPLICATE)
        # cv2.blur anchors the window at its centre (k // 2): keep fully-inside positions.
        inside = means[kh // 2:height - kh + kh // 2 + 1, kw // 2:width - kw + kw // 2 + 1]
        index = np.clip(((inside - _HIST_LO) * scale).astype(np.int64), 0, bins - 1)
        counts = np.bincount((index + channel_offset).ravel(), minlength=len(HIST_RANGES) * bins)
        counts = counts.reshape(len(HIST_RANGES), bins).astype(np.float32)
        out[k] = counts / counts.sum(axis=1, keepdims=True)
    return out


def describe_image(rgb: np.ndarray, *, height: int | None = None,
                   width: int | None = None) -> PhotoDescriptor:
    """Descriptors of a decoded ``(M, N, 3)`` RGB photo (float in [0, 1], or uint8).

    The preview is the photo shrunk to :data:`PREVIEW_SIDE` (never enlarged),
    the first pyramid level and the thumbnail the preview resized to
    :data:`PYRAMID_SIDES` ``[0]``, each next level the one above shrunk.

    ``height`` and ``width`` are the original's upright size when ``rgb`` was
    decoded smaller (JPEG draft); they default to ``rgb``'s own.
    """
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.size == 0:
        msg = f"expected a non-empty (M, N, 3) RGB image, got shape {rgb.shape}"
        raise ValueError(msg)
    # Work in 8 bits up to the first pyramid level: the JPEGs are 8-bit, and so
    # are the quantised features.
    rgb8 = to_uint8(np.ascontiguousarray(rgb))
    # The preview is never enlarged; the pyramid and thumbnail are made from it.
    preview = resize_long_side(rgb8, PREVIEW_SIDE, enlarge=False)
    top = resize_long_side(preview, PYRAMID_SIDES[0])
    levels = pyramid(top)
    thumb = top if PYRAMID_SIDES[0] == THUMB_SIDE else resize_long_side(preview, THUMB_SIDE)
    return PhotoDescriptor(
        pyramid=tuple(quantise(level) for level in levels),
        hist=local_mean_histograms(levels[-1]),
        thumbnail=encode_jpeg(thumb, THUMB_QUALITY),
        preview=encode_jpeg(preview, PREVIEW_QUALITY),
        height=int(rgb.shape[0] if height is None else height),
        width=int(rgb.shape[1] if width is None else width),
    )


def describe_file(source: Path | bytes, *, max_pixels: int = DEFAULT_MAX_PIXELS) -> PhotoDescriptor:
    """Decode a photo (JPEGs at reduced DCT scale when large) and describe it.

    Raises :class:`~worker.engine.io.ImageDecodeError` for files that are not usable photos.
    """
    decoded = decode_image(source, max_pixels=max_pixels, min_long_side=_DECODE_SIDE,
                           as_uint8=True)
    return describe_image(decoded.pixels, height=decoded.height, width=decoded.width)


# --------------------------------------------------------------------------- events


@dataclass(frozen=True, slots=True)
class IndexSummary:
    """Outcome of one :func:`update_index` run (counts of file names unless said).

    ``added``: names indexed with new content, or content the store already
    held under no other name (renamed files); ``described``: photos decoded
    and described (<= ``added``); ``unchanged``: same size and mtime, or same
    content; ``duplicates``: same content as another indexed name, stored
    once; ``removed``: names no longer among the sources; ``rejected``:
    ``(name, reason)`` of unusable files; ``photos``: distinct photos in the
    store afterwards.
    """

    added: int
    described: int
    unchanged: int
    duplicates: int
    removed: int
    rejected: tuple[tuple[str, str], ...]
    photos: int
    elapsed: float


@dataclass(frozen=True, slots=True)
class IndexStarted:
    """``total`` source files, of which ``to_process`` are new or changed."""

    total: int
    to_process: int
    type: Literal["index.started"] = field(default="index.started", init=False)


@dataclass(frozen=True, slots=True)
class IndexProgress:
    """``done`` of the ``total`` files to process are handled, the last one ``name``."""

    done: int
    total: int
    name: str
    type: Literal["index.progress"] = field(default="index.progress", init=False)


@dataclass(frozen=True, slots=True)
class FileRejected:
    """File ``name`` was skipped: ``reason`` says why (corrupt, not an image, too large...)."""

    name: str
    reason: str
    type: Literal["index.rejected"] = field(default="index.rejected", init=False)


@dataclass(frozen=True, slots=True)
class FileDuplicate:
    """File ``name`` has the same bytes as the indexed ``of_name``; stored once."""

    name: str
    of_name: str
    type: Literal["index.duplicate"] = field(default="index.duplicate", init=False)


@dataclass(frozen=True, slots=True)
class IndexFinished:
    """The run is over and committed."""

    summary: IndexSummary
    type: Literal["index.finished"] = field(default="index.finished", init=False)


IndexEvent = IndexStarted | IndexProgress | FileRejected | FileDuplicate | IndexFinished


# --------------------------------------------------------------------------- worker side

_T = TypeVar("_T")
_R = TypeVar("_R")


@dataclass(frozen=True, slots=True)
class _Described:
    sha256: str
    record: PhotoRecord | None
    reason: str | None


def _hash_files(paths: Sequence[str]) -> list[tuple[str | None, str | None]]:
    """SHA-256 of each file, or the reason it cannot be read."""
    out: list[tuple[str | None, str | None]] = []
    for path in paths:
        try:
            with open(path, "rb") as handle:
                out.append((hashlib.file_digest(handle, "sha256").hexdigest(), None))
        except OSError as exc:
            out.append((None, f"cannot read file: {exc.strerror or exc}"))
    return out


def _describe_task(path: str, sha256: str, store: str, max_pixels: int) -> _Described:
    """Read, check the hash, describe, write the JPEGs into the store; return the record."""
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        return _Described(sha256, None, f"cannot read file: {exc.strerror or exc}")
    if hashlib.sha256(data).hexdigest() != sha256:
        return _Described(sha256, None, "file changed while being indexed")
    try:
        descriptor = describe_file(data, max_pixels=max_pixels)
    except ImageDecodeError as exc:
        return _Described(sha256, None, str(exc))
    except MemoryError:
        return _Described(sha256, None, "out of memory while decoding")
    root = Path(store)
    for kind, payload in (("thumb", descriptor.thumbnail), ("preview", descriptor.preview)):
        target = photo_file(root, sha256, kind)
        if not target.parent.is_dir():  # a stat is much cheaper than mkdir(exist_ok=True)
            target.parent.mkdir(parents=True, exist_ok=True)
        # The data is fsync'ed here; the directory entry is committed with the manifest.
        atomic_write_bytes(target, payload, sync_dir=False)
    record = PhotoRecord(sha256, descriptor.pyramid, descriptor.hist,
                         descriptor.height, descriptor.width)
    return _Described(sha256, record, None)


def _make_pool(workers: int) -> ProcessPoolExecutor:
    return process_pool(workers, preload=[__name__])


def _ordered_map(
    executor: Executor | None,
    function: Callable[..., _R],
    items: Iterable[tuple],
    *,
    window: int,
) -> Iterator[_R]:
    """``function(*item)`` for each item, results in order, at most ``window`` in flight."""
    if executor is None:
        for item in items:
            yield function(*item)
        return
    pending: deque[Future[_R]] = deque()
    iterator = iter(items)
    for item in iterator:
        pending.append(executor.submit(function, *item))
        if len(pending) >= window:
            break
    while pending:
        result = pending.popleft().result()
        for item in iterator:
            pending.append(executor.submit(function, *item))
            break
        yield result


def _chunks(items: Sequence[_T], size: int) -> Iterator[Sequence[_T]]:
    for start in range(0, len(items), size):
        yield items[start:start + size]


# --------------------------------------------------------------------------- update


@dataclass(slots=True)
class _Candidate:
    name: str
    path: Path
    size: int
    mtime_ns: int
    old_sha: str | None


def update_index(
    sources: Mapping[str, Path],
    store: Path,
    *,
    max_pixels: int = DEFAULT_MAX_PIXELS,
    workers: int = 2,
    batch_size: int = 256,
) -> Iterator[IndexEvent]:
    """Bring the store at ``store`` in step with ``sources`` (relative name -> file).

    Files whose size and mtime match the store are skipped without being read;
    the others are hashed (SHA-256), and only content the store does not hold
    is decoded and described; names no longer in ``sources`` are forgotten.
    New photos are committed every ``batch_size``, so an interruption loses at
    most the last batch and never leaves a store that does not open. Unusable
    files are reported (:class:`FileRejected`) and skipped; an unchanged
    rejected file is reported again from the store without being re-read.

    ``workers`` processes hash and describe (``workers=1`` runs in this
    process: use it where child processes are not allowed, e.g. inside a
    daemonic pool worker); this process writes the store. Worker processes
    are forked from a ``forkserver`` (``spawn`` where there is none), so as
    with any multiprocessing program a calling script needs an
    ``if __name__ == "__main__":`` guard. Yields :class:`IndexStarted`,
    then :class:`IndexProgress` per processed file (with :class:`FileRejected`
    and :class:`FileDuplicate` as they happen), then :class:`IndexFinished`.

    Raises
    ------
    StoreLockedError
        Another process is writing the store.
    """
    if workers < 1:
        msg = f"workers must be >= 1, got {workers}"
        raise ValueError(msg)
    if batch_size < 1:
        msg = f"batch_size must be >= 1, got {batch_size}"
        raise ValueError(msg)
    if max_pixels < 1:
        msg = f"max_pixels must be >= 1, got {max_pixels}"
        raise ValueError(msg)
    return _update(dict(sources), Path(store), max_pixels=max_pixels, workers=workers,
                   batch_size=batch_size)


def _update(
    sources: dict[str, Path],
    store: Path,
    *,
    max_pixels: int,
    workers: int,
    batch_size: int,
) -> Iterator[IndexEvent]:
    started = time.perf_counter()
    rejected: list[tuple[str, str]] = []
    counts = {"added": 0, "described": 0, "unchanged": 0, "duplicates": 0, "removed": 0}
    with StoreWriter.open(store, pyramid_sides=PYRAMID_SIDES, hist_windows=HIST_WINDOWS,
                          compact_below=max(1, batch_size // 4)) as writer:
        candidates: list[_Candidate] = []
        cached_rejections: list[FileRejected] = []
        for name in sorted(sources):
            path = Path(sources[name])
            try:
                stat = path.stat()
            except OSError as exc:
                writer.forget_file(name)
                reason = f"cannot read file: {exc.strerror or exc}"
                rejected.append((name, reason))
                cached_rejections.append(FileRejected(name, reason))
                continue
            known = writer.files.get(name)
            if known and known["size"] == stat.st_size and known["mtime_ns"] == stat.st_mtime_ns:
                writer.update_source(name, str(path.absolute()))
                counts["unchanged"] += 1
                continue
            bad = writer.rejected.get(name)
            if (bad and bad["size"] == stat.st_size and bad["mtime_ns"] == stat.st_mtime_ns
                    and bad["max_pixels"] == max_pixels):
                rejected.append((name, bad["reason"]))
                cached_rejections.append(FileRejected(name, bad["reason"]))
                continue
            candidates.append(_Candidate(name, path.absolute(), stat.st_size, stat.st_mtime_ns,
                                         known["sha256"] if known else None))
        gone = [name for name in writer.files if name not in sources]
        gone += [name for name in writer.rejected if name not in sources]
        for name in gone:
            if writer.forget_file(name) is not None:
                counts["removed"] += 1
        for candidate in candidates:
            writer.forget_file(candidate.name)

        yield IndexStarted(total=len(sources), to_process=len(candidates))
        yield from cached_rejections

        executor = _make_pool(workers) if workers > 1 and candidates else None
        try:
            yield from _process(candidates, writer, executor, rejected, counts,
                                max_pixels=max_pixels, workers=workers, batch_size=batch_size)
        except BaseException:
            if executor is not None:
                executor.shutdown(wait=False, cancel_futures=True)
            raise
        if executor is not None:
            executor.shutdown(wait=True)
        writer.finish()
        summary = IndexSummary(
            added=counts["added"], described=counts["described"],
            unchanged=counts["unchanged"], duplicates=counts["duplicates"],
            removed=counts["removed"], rejected=tuple(rejected), photos=len(writer),
            elapsed=time.perf_counter() - started,
        )
    yield IndexFinished(summary)


def _process(
    candidates: list[_Candidate],
    writer: StoreWriter,
    executor: Executor | None,
    rejected: list[tuple[str, str]],
    counts: dict[str, int],
    *,
    max_pixels: int,
    workers: int,
    batch_size: int,
) -> Iterator[IndexEvent]:
    """Hash the candidates, describe the new content, commit every ``batch_size`` photos."""
    total = len(candidates)
    done = 0
    window = 4 * workers
    # Phase 1: hash (in chunks, to keep the per-task overhead small).
    hashes: list[tuple[str | None, str | None]] = []
    chunk = 16
    paths = [str(c.path) for c in candidates]
    for result in _ordered_map(executor, _hash_files, ((list(c),) for c in _chunks(paths, chunk)),
                               window=window):
        hashes.extend(result)

    # Decide what each file is: new content, known content, or a duplicate.
    to_describe: dict[str, list[_Candidate]] = {}
    for candidate, (sha, reason) in zip(candidates, hashes, strict=True):
        if sha is None:
            assert reason is not None
            rejected.append((candidate.name, reason))
            writer.set_rejected(candidate.name, size=candidate.size, mtime_ns=candidate.mtime_ns,
                                max_pixels=max_pixels, reason=reason)
            done += 1
            yield FileRejected(candidate.name, reason)
            yield IndexProgress(done, total, candidate.name)
            continue
        if sha in to_describe:
            to_describe[sha].append(candidate)
            continue
        names = writer.photo_names(sha)
        if names is None:
            to_describe[sha] = [candidate]
            continue
        writer.set_file(candidate.name, size=candidate.size, mtime_ns=candidate.mtime_ns,
                        sha256=sha, source=str(candidate.path))
        done += 1
        if names:
            counts["duplicates"] += 1
            yield FileDuplicate(candidate.name, names[0])
        elif candidate.old_sha == sha:
            counts["unchanged"] += 1
        else:
            counts["added"] += 1
        yield IndexProgress(done, total, candidate.name)

    # Phase 2: describe new content in the workers; the JPEGs are written there.
    jobs = ((group[0].path.as_posix(), sha, str(writer.root), max_pixels)
            for sha, group in to_describe.items())
    staged: list[tuple[PhotoRecord, list[_Candidate]]] = []
    for result in _ordered_map(executor, _describe_task, jobs, window=window):
        group = to_describe[result.sha256]
        if result.record is None:
            assert result.reason is not None
            for candidate in group:
                rejected.append((candidate.name, result.reason))
                writer.set_rejected(candidate.name, size=candidate.size,
                                    mtime_ns=candidate.mtime_ns, max_pixels=max_pixels,
                                    reason=result.reason)
                done += 1
                yield FileRejected(candidate.name, result.reason)
                yield IndexProgress(done, total, candidate.name)
            continue
        staged.append((result.record, group))
        counts["added"] += 1
        counts["described"] += 1
        counts["duplicates"] += len(group) - 1
        for candidate in group:
            done += 1
            if candidate is not group[0]:
                yield FileDuplicate(candidate.name, group[0].name)
            yield IndexProgress(done, total, candidate.name)
        if len(staged) >= batch_size:
            _commit(writer, staged)
            staged = []
    _commit(writer, staged)


def _commit(writer: StoreWriter, staged: list[tuple[PhotoRecord, list[_Candidate]]]) -> None:
    """Write one segment for the staged photos, index their names, publish the manifest."""
    writer.add_photos([record for record, _ in staged])
    for record, group in staged:
        for candidate in group:
            writer.set_file(candidate.name, size=candidate.size, mtime_ns=candidate.mtime_ns,
                            sha256=record.sha256, source=str(candidate.path))
    writer.commit()


def find_images(folder: Path, *, exclude: Iterable[Path] = ()) -> dict[str, Path]:
    """Image files under ``folder`` (recursively) by relative POSIX name.

    Files and folders whose name starts with ``.`` are skipped, as is every
    path under ``exclude`` (e.g. a store kept inside the folder). Only names
    with :data:`~worker.engine.io.IMAGE_SUFFIXES` are taken.
    """
    folder = Path(folder)
    if not folder.is_dir():
        msg = f"not a folder: {folder}"
        raise NotADirectoryError(msg)
    excluded = {os.path.realpath(p) for p in exclude}
    found: dict[str, Path] = {}
    stack = [folder]
    while stack:
        current = stack.pop()
        if os.path.realpath(current) in excluded:
            continue
        try:
            entries = list(os.scandir(current))
        except OSError:
            continue
        for entry in entries:
            if entry.name.startswith("."):
                continue
            path = Path(entry.path)
            if entry.is_dir(follow_symlinks=False):
                stack.append(path)
            elif entry.is_file() and is_image_name(entry.name):
                found[path.relative_to(folder).as_posix()] = path
    return found


def index_folder(folder: Path, store: Path, **kwargs: int) -> Iterator[IndexEvent]:
    """:func:`update_index` over every image file under ``folder`` (see :func:`find_images`).

    A store inside the folder is not indexed; keyword arguments go to :func:`update_index`.
    """
    sources = find_images(Path(folder), exclude=[Path(store)])
    return update_index(sources, Path(store), **kwargs)
