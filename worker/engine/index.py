"""The incremental library index (ALGORITHM.md section 2; thesis 4.4, 7.1).

:func:`update_index` keeps a store (:mod:`worker.engine.store`) in step with a
set of files: only new content is decoded, described once
(:func:`worker.engine.descriptors.describe_file`) in worker processes and
committed in batches. It reports what it does as :data:`IndexEvent` values; it
never prints. :func:`index_folder` does the same for every image under a folder
(:func:`find_images`).

Besides the descriptors, every photo gets its per-photo maps
(:data:`MAPS`: the SIFT features of :mod:`worker.engine.recognition`, from its
preview). A store indexed before a map existed (or with another version of
it) is upgraded by the next update: only the missing maps are computed, from
the stored previews (or, where a preview is unreadable, from the original).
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

from worker.engine.content import CONTENT_VERSION, content_map, detect_faces
from worker.engine.descriptors import HIST_WINDOWS, PYRAMID_SIDES, describe_file
from worker.engine.io import (
    DEFAULT_MAX_PIXELS,
    ImageDecodeError,
    atomic_write_bytes,
    encode_png,
    is_image_name,
    read_image,
    to_uint8,
)
from worker.engine.parallel import process_pool
from worker.engine.recognition import (
    MAP_NAME,
    SIFT_VERSION,
    PhotoFeatures,
    decode_features,
    encode_features,
    features_of_jpeg,
)
from worker.engine.store import PhotoRecord, StoreWriter, photo_file

#: The per-photo maps the index computes: name -> descriptor version.
MAPS = {MAP_NAME: SIFT_VERSION}

__all__ = [
    "FileDuplicate",
    "FileRejected",
    "IndexEvent",
    "IndexFinished",
    "IndexProgress",
    "IndexStarted",
    "IndexSummary",
    "MapsUpgraded",
    "find_images",
    "index_folder",
    "update_index",
]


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
    store afterwards; ``upgraded``: photos of an older store whose missing
    maps were computed.
    """

    added: int
    described: int
    unchanged: int
    duplicates: int
    removed: int
    rejected: tuple[tuple[str, str], ...]
    photos: int
    elapsed: float
    upgraded: int = 0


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


@dataclass(frozen=True, slots=True)
class MapsUpgraded:
    """The store lacked map ``map`` for ``photos`` photos (indexed by an older version):
    ``computed`` of them got it from their stored previews or originals; the others are
    reported as :class:`FileRejected` and dropped."""

    map: str
    photos: int
    computed: int
    type: Literal["index.upgraded"] = field(default="index.upgraded", init=False)


IndexEvent = (IndexStarted | IndexProgress | FileRejected | FileDuplicate | MapsUpgraded
              | IndexFinished)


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
    _write_photo_files(root, sha256, {"thumb": descriptor.thumbnail,
                                      "preview": descriptor.preview,
                                      "content": encode_png(descriptor.content)})
    maps = _write_maps(root, sha256, descriptor.preview, descriptor.sift)
    record = PhotoRecord(sha256, descriptor.pyramid, descriptor.hist,
                         descriptor.height, descriptor.width, content=CONTENT_VERSION,
                         faces=tuple(tuple(map(float, box)) for box in descriptor.faces),
                         maps=maps)
    return _Described(sha256, record, None)


def _write_photo_files(root: Path, sha256: str, payloads: Mapping[str, bytes]) -> None:
    """Write a photo's files into the store (``kind -> bytes``, see ``photo_file``)."""
    for kind, payload in payloads.items():
        target = photo_file(root, sha256, kind)
        if not target.parent.is_dir():  # a stat is much cheaper than mkdir(exist_ok=True)
            target.parent.mkdir(parents=True, exist_ok=True)
        # The data is fsync'ed here; the directory entry is committed with the manifest.
        atomic_write_bytes(target, payload, sync_dir=False)


def _write_maps(root: Path, sha256: str, preview: bytes,
                features: PhotoFeatures | None = None) -> dict[str, int]:
    """Write the photo's maps (:data:`MAPS`), computed from its preview JPEG unless
    ``features`` (the same, computed before) are given."""
    features = features if features is not None else features_of_jpeg(preview)
    _write_photo_files(root, sha256, {MAP_NAME: encode_features(features)})
    return {MAP_NAME: len(features)}


def _map_task(sha256: str, store: str, sources: Sequence[str],
              max_pixels: int) -> tuple[str, dict[str, int] | None, str | None]:
    """The missing maps of a stored photo: from its preview, else from its original
    (whose preview and thumbnail are then written again). ``(sha, maps, reason)``."""
    root = Path(store)
    try:
        preview = photo_file(root, sha256, "preview").read_bytes()
        return sha256, _write_maps(root, sha256, preview), None
    except (OSError, ValueError) as exc:
        problem = f"its stored preview is unreadable ({exc})"
    for source in sources:
        try:
            data = Path(source).read_bytes()
            if hashlib.sha256(data).hexdigest() != sha256:
                continue
            descriptor = describe_file(data, max_pixels=max_pixels)
        except (OSError, ImageDecodeError, MemoryError):
            continue
        _write_photo_files(root, sha256, {"thumb": descriptor.thumbnail,
                                          "preview": descriptor.preview})
        return sha256, _write_maps(root, sha256, descriptor.preview, descriptor.sift), None
    reason = (f"cannot upgrade the store: {problem} and the original file cannot be read "
              "with the same content; add the photo again")
    return sha256, None, reason


def _content_task(sha256: str, store: str) -> tuple[str, list[list[float]] | None]:
    """Content map and faces of a stored photo from its preview and SIFT features
    (store upgrade, after the maps'); ``None`` faces when the preview cannot be read."""
    root = Path(store)
    try:
        preview_path = photo_file(root, sha256, "preview")
        preview = to_uint8(read_image(preview_path))
        try:
            features = decode_features(photo_file(root, sha256, MAP_NAME))
        except (OSError, ValueError):
            features = features_of_jpeg(preview_path.read_bytes())
    except (OSError, ImageDecodeError, ValueError):
        return sha256, None
    faces = detect_faces(preview)
    content = content_map(preview, faces, keypoints=features.points)
    atomic_write_bytes(photo_file(root, sha256, "content"), encode_png(content),
                       sync_dir=False)
    return sha256, faces.tolist()


def _upgrade_content(writer: StoreWriter, executor: Executor | None, workers: int) -> None:
    """Give every photo indexed before content maps (or with an older one) its map,
    from the stored preview; committed with the rest of the update."""
    missing = writer.missing_content(CONTENT_VERSION)
    jobs = ((sha, str(writer.root)) for sha in missing)
    for sha, faces in _ordered_map(executor, _content_task, jobs, window=4 * workers):
        if faces is not None:
            writer.set_content(sha, CONTENT_VERSION, faces)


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
    counts = {"added": 0, "described": 0, "unchanged": 0, "duplicates": 0, "removed": 0,
              "upgraded": 0}
    with StoreWriter.open(store, pyramid_sides=PYRAMID_SIDES, hist_windows=HIST_WINDOWS,
                          maps=MAPS, compact_below=max(1, batch_size // 4)) as writer:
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

        upgrade = bool(writer.missing_content(CONTENT_VERSION))
        busy = candidates or writer.missing_map(MAP_NAME) or upgrade
        executor = _make_pool(workers) if workers > 1 and busy else None
        try:
            yield from _process(candidates, writer, executor, rejected, counts,
                                max_pixels=max_pixels, workers=workers, batch_size=batch_size)
            yield from _upgrade(writer, executor, rejected, counts, max_pixels=max_pixels,
                                window=4 * workers)
            if upgrade:
                _upgrade_content(writer, executor, workers)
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
            elapsed=time.perf_counter() - started, upgraded=counts["upgraded"],
        )
    yield IndexFinished(summary)


@dataclass(slots=True)
class _Tally:
    """Files handled so far of ``total``: the counter of the progress events."""

    total: int
    done: int = 0

    def step(self, name: str) -> IndexProgress:
        self.done += 1
        return IndexProgress(self.done, self.total, name)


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
    tally = _Tally(len(candidates))
    window = 4 * workers
    hashes = _hash_all(candidates, executor, window=window)
    to_describe: dict[str, list[_Candidate]] = {}
    yield from _sort_by_content(candidates, hashes, writer, to_describe, rejected, counts,
                                tally, max_pixels=max_pixels)
    yield from _describe_new(to_describe, writer, executor, rejected, counts, tally,
                             max_pixels=max_pixels, window=window, batch_size=batch_size)


def _hash_all(candidates: list[_Candidate], executor: Executor | None, *,
              window: int) -> list[tuple[str | None, str | None]]:
    """``(sha256, None)`` or ``(None, reason)`` per candidate, hashed in chunks of 16 (to
    keep the per-task overhead small)."""
    paths = [str(c.path) for c in candidates]
    hashes: list[tuple[str | None, str | None]] = []
    for result in _ordered_map(executor, _hash_files, ((list(c),) for c in _chunks(paths, 16)),
                               window=window):
        hashes.extend(result)
    return hashes


def _reject(candidate: _Candidate, reason: str, writer: StoreWriter,
            rejected: list[tuple[str, str]], tally: _Tally, *,
            max_pixels: int) -> Iterator[IndexEvent]:
    """Record a file that cannot be indexed, with its reason, and report it."""
    rejected.append((candidate.name, reason))
    writer.set_rejected(candidate.name, size=candidate.size, mtime_ns=candidate.mtime_ns,
                        max_pixels=max_pixels, reason=reason)
    yield FileRejected(candidate.name, reason)
    yield tally.step(candidate.name)


def _sort_by_content(
    candidates: list[_Candidate],
    hashes: list[tuple[str | None, str | None]],
    writer: StoreWriter,
    to_describe: dict[str, list[_Candidate]],
    rejected: list[tuple[str, str]],
    counts: dict[str, int],
    tally: _Tally,
    *,
    max_pixels: int,
) -> Iterator[IndexEvent]:
    """Decide what each file is: unreadable (rejected), known content (recorded now, a
    duplicate or unchanged) or new content, gathered in ``to_describe`` by its hash."""
    for candidate, (sha, reason) in zip(candidates, hashes, strict=True):
        if sha is None:
            assert reason is not None
            yield from _reject(candidate, reason, writer, rejected, tally, max_pixels=max_pixels)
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
        progress = tally.step(candidate.name)
        if names:
            counts["duplicates"] += 1
            yield FileDuplicate(candidate.name, names[0])
        elif candidate.old_sha == sha:
            counts["unchanged"] += 1
        else:
            counts["added"] += 1
        yield progress


def _describe_new(
    to_describe: dict[str, list[_Candidate]],
    writer: StoreWriter,
    executor: Executor | None,
    rejected: list[tuple[str, str]],
    counts: dict[str, int],
    tally: _Tally,
    *,
    max_pixels: int,
    window: int,
    batch_size: int,
) -> Iterator[IndexEvent]:
    """Describe the new content in the workers (the JPEGs are written there) and commit
    every ``batch_size`` photos; a file that cannot be described is rejected by name."""
    jobs = ((group[0].path.as_posix(), sha, str(writer.root), max_pixels)
            for sha, group in to_describe.items())
    staged: list[tuple[PhotoRecord, list[_Candidate]]] = []
    for result in _ordered_map(executor, _describe_task, jobs, window=window):
        group = to_describe[result.sha256]
        if result.record is None:
            assert result.reason is not None
            for candidate in group:
                yield from _reject(candidate, result.reason, writer, rejected, tally,
                                   max_pixels=max_pixels)
            continue
        staged.append((result.record, group))
        counts["added"] += 1
        counts["described"] += 1
        counts["duplicates"] += len(group) - 1
        for candidate in group:
            progress = tally.step(candidate.name)
            if candidate is not group[0]:
                yield FileDuplicate(candidate.name, group[0].name)
            yield progress
        if len(staged) >= batch_size:
            _commit(writer, staged)
            staged = []
    _commit(writer, staged)


def _upgrade(
    writer: StoreWriter,
    executor: Executor | None,
    rejected: list[tuple[str, str]],
    counts: dict[str, int],
    *,
    max_pixels: int,
    window: int,
) -> Iterator[IndexEvent]:
    """Compute the maps the stored photos lack (a store of an older version)."""
    missing = writer.missing_map(MAP_NAME)
    if not missing:
        return
    jobs = []
    for sha in missing:
        names = writer.photo_names(sha) or []
        jobs.append((sha, str(writer.root), [writer.files[n]["source"] for n in names],
                     max_pixels))
    written: dict[str, int] = {}
    for sha, maps, reason in _ordered_map(executor, _map_task, jobs, window=window):
        if maps is not None:
            written[sha] = maps[MAP_NAME]
            continue
        assert reason is not None
        for name in writer.photo_names(sha) or []:
            known = writer.files[name]
            rejected.append((name, reason))
            writer.set_rejected(name, size=known["size"], mtime_ns=known["mtime_ns"],
                                max_pixels=max_pixels, reason=reason)
            yield FileRejected(name, reason)
    writer.set_maps(MAP_NAME, written)
    writer.commit()
    counts["upgraded"] += len(written)
    yield MapsUpgraded(MAP_NAME, len(missing), len(written))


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
