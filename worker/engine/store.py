"""The on-disk photo store: packed descriptor segments and the :class:`Library` reader.

Layout (ALGORITHM.md section 2: everything matching needs, computed once)::

    STORE/manifest.json               the commit point, replaced atomically, written last
    STORE/segments/seg-<id>.bin       packed uint8 (h, w, 4) pyramids of a batch of photos
    STORE/segments/seg-<id>.hist.npy  (n, W, 4, 8) float32 local-mean histograms of that batch
    STORE/photos/<sha[:2]>/<sha>.thumb.jpg, <sha>.preview.jpg
    STORE/photos/<sha[:2]>/<sha>.content.png  uint8 content map (worker.engine.content)
    STORE/photos/<sha[:2]>/<sha>.<map>.npz  per-photo maps (``sift``: recognition.py)
    STORE/.lock                       fcntl.flock: one writer at a time
    STORE/.writing                    present while a writer runs (a crash leaves it behind)

manifest.json holds ``format``, the descriptor parameters (``pyramid_sides``,
``hist_windows``, ``tau_gain``), ``segments`` (id -> photos, bytes),
``photos`` (sha256 -> segment, row, offset, shapes, width, height, names, and
``content`` (the content map's version) with ``faces`` (boxes in fractions)),
``files`` (relative name -> size, mtime_ns, sha256, source) and
``rejected`` (name -> size, mtime_ns, max_pixels, reason: bad files are not
decoded again while unchanged) and ``maps`` (map name -> descriptor version of
the per-photo map files; a photo's entry lists, under ``maps``, the maps it
has). Format 1 had no maps: a writer opening it upgrades it in place (its
photos then lack every map until the indexer computes them,
:meth:`StoreWriter.missing_map`), and a reader reads it as such.

A photo is identified by the SHA-256 of its file's bytes. Its pyramid levels
lie back to back at ``offset`` in its segment, level ``k`` of shape
``shapes[k] + [4]``; its histograms are row ``row`` of the segment's
``.hist.npy``. Segment and photo files are written before the manifest that
refers to them, so whatever happens to a writer, the last manifest describes
a complete store; files it does not refer to are swept by the next writer.

Feature channels are stored as uint8 with the fixed maps of :func:`quantise`
(Y, I, Q, tau); :func:`dequantise` inverts them to within half a step.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import secrets
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Self

import cv2
import numpy as np

from worker.engine.color import IQ_BOUND
from worker.engine.content import CONTENT_VERSION, content_map
from worker.engine.io import (
    atomic_open,
    atomic_write_bytes,
    decode_image,
    fsync_directory,
    read_image,
)

__all__ = [
    "CHANNELS",
    "FORMAT_VERSION",
    "TAU_GAIN",
    "Library",
    "PhotoRecord",
    "StoreError",
    "StoreLockedError",
    "StoreNotFoundError",
    "StoreWriter",
    "dequantise",
    "photo_file",
    "quantise",
]

FORMAT_VERSION = 2
#: Formats this version reads (format 1: no per-photo maps, upgraded by the next writer).
READABLE_FORMATS = (1, 2)
MANIFEST = "manifest.json"
SEGMENTS = "segments"
PHOTOS = "photos"
LOCK = ".lock"
WRITING = ".writing"

#: The four feature channels of every pyramid level, in storage order.
CHANNELS = ("Y", "I", "Q", "tau")
#: Texture contrast is stored as ``tau * TAU_GAIN`` (photo tau rarely exceeds 0.25).
TAU_GAIN = 4.0

# quantised = (value + _OFFSET) * _SCALE, per channel.
_OFFSET = np.array([0.0, IQ_BOUND, IQ_BOUND, 0.0], dtype=np.float32)
_SCALE = np.array(
    [255.0, 255.0 / (2 * IQ_BOUND), 255.0 / (2 * IQ_BOUND), 255.0 * TAU_GAIN], dtype=np.float32
)
_INV_SCALE = (1.0 / _SCALE).astype(np.float32)
# The same map as a 4x5 affine matrix for cv2.transform (one pass over the pixels).
_AFFINE = np.concatenate([np.diag(_SCALE), (_OFFSET * _SCALE)[:, None]], axis=1).astype(np.float32)


class StoreError(RuntimeError):
    """The photo store is missing, unreadable or busy."""


class StoreNotFoundError(StoreError, FileNotFoundError):
    """There is no (non-empty) photo store at the given path."""


class StoreLockedError(StoreError):
    """Another process is writing the store."""


def quantise(features: np.ndarray) -> np.ndarray:
    """``(h, w, 4)`` float Y, I, Q, tau -> uint8 (Y*255, I and Q over +-IQ_BOUND, tau*TAU_GAIN*255).

    Values outside the ranges are clipped; the step is 1/255 in Y, 2*IQ_BOUND/255
    in I and Q, 1/(255*TAU_GAIN) in tau.
    """
    if features.ndim != 3 or features.shape[2] != len(CHANNELS):
        msg = f"expected (h, w, 4) Y, I, Q, tau features, got shape {features.shape}"
        raise ValueError(msg)
    scaled = cv2.transform(np.ascontiguousarray(features, dtype=np.float32), _AFFINE)
    np.maximum(scaled, 0.0, out=scaled)
    # Rounds to nearest and saturates at 255 (the input is >= 0, so "Abs" is a no-op).
    return cv2.convertScaleAbs(scaled)


#: ``dequantise(q) = q * QUANT_STEP - QUANT_OFFSET`` per channel (Y, I, Q, tau).
QUANT_STEP = _INV_SCALE
QUANT_OFFSET = _OFFSET


def dequantise(quantised: np.ndarray) -> np.ndarray:
    """Inverse of :func:`quantise`: uint8 ``(h, w, 4)`` -> float32 Y, I, Q, tau."""
    if quantised.ndim != 3 or quantised.shape[2] != len(CHANNELS):
        msg = f"expected (h, w, 4) quantised features, got shape {quantised.shape}"
        raise ValueError(msg)
    if quantised.dtype != np.uint8:
        msg = f"expected uint8 quantised features, got dtype {quantised.dtype}"
        raise ValueError(msg)
    return quantised.astype(np.float32) * _INV_SCALE - _OFFSET


#: The files kept per photo beside the segments, by kind: file name suffix.
PHOTO_FILES = {"thumb": "thumb.jpg", "preview": "preview.jpg", "sift": "sift.npz",
               "content": "content.png"}


def photo_file(store: Path, sha256: str, kind: str) -> Path:
    """Path of a photo's ``"thumb"`` or ``"preview"`` JPEG, its content map
    (``"content"``) or one of its maps (``"sift"``), inside the store."""
    if kind not in PHOTO_FILES:
        msg = f"kind must be one of {', '.join(map(repr, PHOTO_FILES))}, got {kind!r}"
        raise ValueError(msg)
    return Path(store) / PHOTOS / sha256[:2] / f"{sha256}.{PHOTO_FILES[kind]}"


def _segment_paths(store: Path, segment: str) -> tuple[Path, Path]:
    base = Path(store) / SEGMENTS / f"seg-{segment}"
    return base.with_name(base.name + ".bin"), base.with_name(base.name + ".hist.npy")


def _no_store(store: Path) -> StoreNotFoundError:
    return StoreNotFoundError(f"no photo store at {store}: run `photocollage index`")


def manifest_version(store: str | os.PathLike[str]) -> int:
    """A number that changes whenever the store commits (its manifest's mtime in ns)."""
    return os.stat(Path(store) / MANIFEST).st_mtime_ns


def _read_manifest(store: Path) -> dict[str, Any]:
    path = Path(store) / MANIFEST
    try:
        manifest = json.loads(path.read_bytes())
    except FileNotFoundError:
        raise _no_store(store) from None
    except (OSError, ValueError) as exc:
        msg = f"unreadable photo store manifest {path}: {exc}"
        raise StoreError(msg) from exc
    if not isinstance(manifest, dict) or manifest.get("format") not in READABLE_FORMATS:
        found = manifest.get("format") if isinstance(manifest, dict) else None
        msg = (f"photo store {store} has format {found!r}, this version reads "
               f"{' and '.join(map(str, READABLE_FORMATS))}")
        raise StoreError(msg)
    manifest.setdefault("maps", {})
    return manifest


# --------------------------------------------------------------------------- write side


def _upgrade_maps(manifest: dict[str, Any], maps: Mapping[str, int]) -> bool:
    """Bring a manifest to this format: record the maps' versions, drop stale maps from
    the photos. Returns whether anything changed."""
    changed = manifest.get("format") != FORMAT_VERSION
    manifest["format"] = FORMAT_VERSION
    recorded = manifest.setdefault("maps", {})
    for name, version in maps.items():
        if recorded.get(name) == version:
            continue
        recorded[name] = int(version)
        for entry in manifest["photos"].values():
            entry.get("maps", {}).pop(name, None)
        changed = True
    return changed


@dataclass(frozen=True, slots=True)
class PhotoRecord:
    """What the store keeps of one photo besides its JPEG files.

    ``pyramid`` holds the quantised ``(h, w, 4)`` uint8 levels, largest first;
    ``hist`` the ``(W, 4, 8)`` float32 histograms; ``height``/``width`` the
    original's upright size; ``maps`` the per-photo map files already written
    (name -> a small int, e.g. the keypoint count).
    """

    sha256: str
    pyramid: tuple[np.ndarray, ...]
    hist: np.ndarray
    height: int
    width: int
    #: version of the content map written beside the JPEGs (0: none) and the face boxes
    content: int = 0
    faces: tuple[tuple[float, float, float, float], ...] = ()
    maps: Mapping[str, int] = field(default_factory=dict)


class StoreWriter:
    """Exclusive, crash-safe writer of a store (use :meth:`open` as a context manager).

    Changes accumulate in memory: :meth:`add_photos` writes one new segment at
    once, :meth:`commit` publishes everything so far by replacing the
    manifest, :meth:`finish` drops photos left without a file name, deletes or
    compacts segments and commits. Leaving the context with an exception
    publishes nothing more; the previous manifest stays valid.
    """

    def __init__(
        self,
        root: Path,
        manifest: dict[str, Any],
        lock_fd: int,
        *,
        compact_below: int,
    ) -> None:
        self.root = root
        self._manifest = manifest
        self._lock_fd = lock_fd
        self._compact_below = compact_below
        self._dirty = False

    # -- opening / closing

    @classmethod
    @contextlib.contextmanager
    def open(
        cls,
        root: str | os.PathLike[str],
        *,
        pyramid_sides: Sequence[int],
        hist_windows: Sequence[float],
        maps: Mapping[str, int] | None = None,
        compact_below: int = 64,
    ) -> Iterator[Self]:
        """Lock the store at ``root`` (created if missing) and load its manifest.

        A store written with other descriptor parameters (pyramid sides,
        histogram windows, tau gain) is started afresh: its photos will be
        described again and its old segments swept. ``maps``: the per-photo
        maps the caller computes, name -> descriptor version; a map recorded
        with another version is dropped from every photo (see
        :meth:`missing_map`). ``compact_below``: at :meth:`finish`, segments
        with fewer live photos than this are merged.
        """
        root = Path(root)
        (root / SEGMENTS).mkdir(parents=True, exist_ok=True)
        (root / PHOTOS).mkdir(exist_ok=True)
        lock_fd = os.open(root / LOCK, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            try:
                fcntl.flock(lock_fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                msg = f"another process is writing the photo store at {root}"
                raise StoreLockedError(msg) from None
            fresh = {
                "format": FORMAT_VERSION,
                "pyramid_sides": [int(s) for s in pyramid_sides],
                "hist_windows": [float(w) for w in hist_windows],
                "tau_gain": TAU_GAIN,
                "segments": {},
                "photos": {},
                "files": {},
                "rejected": {},
                "maps": {},
            }
            try:
                manifest = _read_manifest(root)
            except StoreError:
                manifest = fresh
            if any(manifest.get(key) != fresh[key] for key in ("pyramid_sides", "hist_windows",
                                                               "tau_gain")):
                manifest = fresh
            manifest.setdefault("rejected", {})
            upgraded = _upgrade_maps(manifest, dict(maps or {}))
            # After a crash or a reset, photo files may be left that no manifest refers to.
            sweep_photos = (root / WRITING).exists() or (
                manifest is fresh and (root / MANIFEST).exists()
            )
            (root / WRITING).touch()
            writer = cls(root, manifest, lock_fd, compact_below=compact_below)
            writer._dirty = manifest is fresh or upgraded  # a new store gets a manifest
            writer._sweep(photos=sweep_photos)
            yield writer
            (root / WRITING).unlink(missing_ok=True)
        finally:
            os.close(lock_fd)  # releases the flock

    def _sweep(self, *, photos: bool) -> None:
        """Delete segment files (and, after a crash, photo files) the manifest does not use."""
        live = {f"seg-{seg}{ext}" for seg in self._manifest["segments"]
                for ext in (".bin", ".hist.npy")}
        for entry in os.scandir(self.root / SEGMENTS):
            if entry.name not in live:
                with contextlib.suppress(OSError):
                    os.unlink(entry.path)
        for entry in os.scandir(self.root):
            if entry.name.startswith(f".{MANIFEST}.") and entry.name.endswith(".tmp"):
                with contextlib.suppress(OSError):
                    os.unlink(entry.path)
        if not photos:
            return
        known = self._manifest["photos"]
        for folder in os.scandir(self.root / PHOTOS):
            if not folder.is_dir():
                continue
            for entry in os.scandir(folder.path):
                sha = entry.name.split(".", 1)[0]
                if entry.name.startswith(".") or sha not in known:
                    with contextlib.suppress(OSError):
                        os.unlink(entry.path)

    # -- reading the in-memory state

    @property
    def files(self) -> Mapping[str, Mapping[str, Any]]:
        """Indexed files: relative name -> {size, mtime_ns, sha256, source}."""
        return self._manifest["files"]

    @property
    def rejected(self) -> Mapping[str, Mapping[str, Any]]:
        """Files rejected before: name -> {size, mtime_ns, max_pixels, reason}."""
        return self._manifest["rejected"]

    def photo_names(self, sha256: str) -> list[str] | None:
        """Names under which a stored photo is indexed ([] if none left), None if not stored."""
        entry = self._manifest["photos"].get(sha256)
        return None if entry is None else list(entry["names"])

    def __len__(self) -> int:
        return sum(1 for entry in self._manifest["photos"].values() if entry["names"])

    def missing_map(self, name: str) -> list[str]:
        """The photos indexed under some name that lack the map ``name`` (sorted sha256)."""
        return sorted(sha for sha, entry in self._manifest["photos"].items()
                      if entry["names"] and name not in entry.get("maps", {}))

    # -- changing it

    def set_maps(self, name: str, written: Mapping[str, int]) -> None:
        """Record that the map ``name`` of each photo of ``written`` (sha256 -> info) is in
        its file (already fsync'ed; its folder is synced here)."""
        photos = self._manifest["photos"]
        for folder in sorted({photo_file(self.root, sha, name).parent for sha in written}):
            fsync_directory(folder)
        for sha, info in written.items():
            photos[sha].setdefault("maps", {})[name] = int(info)
        self._dirty = bool(written) or self._dirty

    def set_file(self, name: str, *, size: int, mtime_ns: int, sha256: str, source: str) -> None:
        """Index file ``name`` as the stored photo ``sha256`` (which must exist)."""
        photo = self._manifest["photos"][sha256]
        self.forget_file(name)
        self._manifest["files"][name] = {
            "size": int(size), "mtime_ns": int(mtime_ns), "sha256": sha256, "source": source,
        }
        if name not in photo["names"]:
            photo["names"] = sorted([*photo["names"], name])
        self._dirty = True

    def update_source(self, name: str, source: str) -> None:
        """Record that an unchanged file is now found at ``source``."""
        entry = self._manifest["files"][name]
        if entry["source"] != source:
            entry["source"] = source
            self._dirty = True

    def forget_file(self, name: str) -> str | None:
        """Stop indexing ``name``; returns the sha it had. Its photo stays until :meth:`finish`."""
        self._manifest["rejected"].pop(name, None)
        entry = self._manifest["files"].pop(name, None)
        if entry is None:
            return None
        photo = self._manifest["photos"].get(entry["sha256"])
        if photo is not None and name in photo["names"]:
            photo["names"] = [n for n in photo["names"] if n != name]
        self._dirty = True
        return entry["sha256"]

    def set_rejected(self, name: str, *, size: int, mtime_ns: int, max_pixels: int,
                     reason: str) -> None:
        """Remember a rejection so an unchanged bad file is not decoded again."""
        self.forget_file(name)
        self._manifest["rejected"][name] = {
            "size": int(size), "mtime_ns": int(mtime_ns), "max_pixels": int(max_pixels),
            "reason": reason,
        }
        self._dirty = True

    def add_photos(self, records: Sequence[PhotoRecord]) -> None:
        """Write ``records`` as one new segment (not yet published: see :meth:`commit`)."""
        records = [r for r in records if r.sha256 not in self._manifest["photos"]]
        if not records:
            return
        # Their JPEGs were fsync'ed by whoever wrote them; make the names durable too.
        for folder in sorted({photo_file(self.root, r.sha256, "thumb").parent for r in records}):
            fsync_directory(folder)
        segment = self._write_segment(
            [r.pyramid for r in records], np.stack([r.hist for r in records])
        )
        for row, (record, offset) in enumerate(zip(records, segment["offsets"], strict=True)):
            self._manifest["photos"][record.sha256] = {
                "segment": segment["id"],
                "row": row,
                "offset": offset,
                "shapes": [list(level.shape[:2]) for level in record.pyramid],
                "width": int(record.width),
                "height": int(record.height),
                "names": [],
                "maps": {name: int(info) for name, info in record.maps.items()},
            }
            if record.content:
                self.set_content(record.sha256, record.content, record.faces)
        self._dirty = True

    def set_content(self, sha256: str, version: int,
                    faces: Sequence[Sequence[float]]) -> None:
        """Record that ``sha256``'s content map of ``version`` is written, with its faces."""
        entry = self._manifest["photos"][sha256]
        entry["content"] = int(version)
        entry["faces"] = [[round(float(v), 4) for v in box] for box in faces]
        self._dirty = True

    def missing_content(self, version: int) -> list[str]:
        """Photos (sha256, sorted) whose content map is older than ``version`` or absent."""
        return sorted(sha for sha, entry in self._manifest["photos"].items()
                      if entry.get("content", 0) < version)

    def _write_segment(
        self, pyramids: Sequence[Sequence[np.ndarray]], hist: np.ndarray
    ) -> dict[str, Any]:
        segment = secrets.token_hex(8)
        bin_path, hist_path = _segment_paths(self.root, segment)
        offsets = []
        position = 0
        with atomic_open(bin_path, "wb") as handle:
            for levels in pyramids:
                offsets.append(position)
                for level in levels:
                    if level.dtype != np.uint8 or level.ndim != 3 or level.shape[2] != 4:
                        msg = f"pyramid levels must be (h, w, 4) uint8, got {level.shape}"
                        raise ValueError(msg)
                    data = np.ascontiguousarray(level)
                    handle.write(memoryview(data).cast("B"))
                    position += data.nbytes
        with atomic_open(hist_path, "wb") as handle:
            np.save(handle, np.ascontiguousarray(hist, dtype=np.float32))
        self._manifest["segments"][segment] = {"photos": len(pyramids), "bytes": position}
        return {"id": segment, "offsets": offsets}

    def commit(self) -> None:
        """Publish every change so far: replace manifest.json atomically."""
        if not self._dirty:
            return
        data = json.dumps(self._manifest, separators=(",", ":")).encode()
        atomic_write_bytes(self.root / MANIFEST, data)
        self._dirty = False

    def finish(self) -> list[str]:
        """Drop photos without names, delete empty segments, compact sparse ones, commit.

        Segments less than half live, and all segments holding fewer than
        ``compact_below`` live photos when there is more than one of them, are
        rewritten into new segments. Returns the sha256 of the dropped photos.
        """
        photos = self._manifest["photos"]
        dropped = [sha for sha, entry in photos.items() if not entry["names"]]
        for sha in dropped:
            del photos[sha]
        if dropped:
            self._dirty = True
        live: dict[str, list[str]] = {seg: [] for seg in self._manifest["segments"]}
        for sha, entry in photos.items():
            live[entry["segment"]].append(sha)
        sparse = {seg for seg, shas in live.items()
                  if shas and len(shas) * 2 < self._manifest["segments"][seg]["photos"]}
        small = {seg for seg, shas in live.items() if 0 < len(shas) < self._compact_below}
        if len(small) > 1:
            sparse |= small
        obsolete = {seg for seg, shas in live.items() if not shas} | sparse
        if sparse:
            self._rewrite([sha for seg in sorted(sparse) for sha in sorted(live[seg])])
        for seg in obsolete:
            del self._manifest["segments"][seg]
            self._dirty = True
        self.commit()
        for seg in obsolete:
            for path in _segment_paths(self.root, seg):
                path.unlink(missing_ok=True)
        for sha in dropped:
            for kind in PHOTO_FILES:
                photo_file(self.root, sha, kind).unlink(missing_ok=True)
        return dropped

    def _rewrite(self, shas: Sequence[str]) -> None:
        """Copy live photos out of old segments into one new segment."""
        photos = self._manifest["photos"]
        maps: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        pyramids, hists = [], []
        for sha in shas:
            entry = photos[sha]
            seg = entry["segment"]
            if seg not in maps:
                bin_path, hist_path = _segment_paths(self.root, seg)
                maps[seg] = (np.fromfile(bin_path, dtype=np.uint8), np.load(hist_path))
            data, hist = maps[seg]
            pyramids.append(_levels(data, entry["offset"], entry["shapes"]))
            hists.append(hist[entry["row"]])
        segment = self._write_segment(pyramids, np.stack(hists))
        for row, (sha, offset) in enumerate(zip(shas, segment["offsets"], strict=True)):
            photos[sha].update(segment=segment["id"], row=row, offset=offset)
        self._dirty = True


def _levels(data: np.ndarray, offset: int, shapes: Iterable[Sequence[int]]) -> list[np.ndarray]:
    """Views of a photo's pyramid levels in a segment's flat uint8 buffer."""
    levels = []
    for height, width in shapes:
        size = height * width * len(CHANNELS)
        levels.append(data[offset:offset + size].reshape(height, width, len(CHANNELS)))
        offset += size
    return levels


# --------------------------------------------------------------------------- read side


class Library:
    """Read-only view of a photo store for matching (use :meth:`open`).

    Photos are ordered by sha256, so index ``i`` is stable for a given store
    content. ``hist`` is ``(N, W, 4, 8)`` float32 (W = ``len(hist_windows)``;
    channels Y, I, Q, tau), ``sizes`` ``(N, 2)`` int (height, width) of the
    originals. Pyramid pixels stay in memory-mapped segment files until used.
    """

    def __init__(
        self,
        root: Path,
        manifest: Mapping[str, Any],
        shas: list[str],
        segments: Mapping[str, np.ndarray],
        hist: np.ndarray,
    ) -> None:
        photos = manifest["photos"]
        files = manifest["files"]
        self.root = root
        self.sha256: list[str] = shas
        self.names: list[str] = [photos[sha]["names"][0] for sha in shas]
        self.hist: np.ndarray = hist
        self.hist_windows: tuple[float, ...] = tuple(manifest["hist_windows"])
        self.pyramid_sides: tuple[int, ...] = tuple(manifest["pyramid_sides"])
        #: descriptor version of each per-photo map the store records (name -> version)
        self.map_versions: dict[str, int] = dict(manifest.get("maps", {}))
        self.sizes: np.ndarray = np.array(
            [(photos[sha]["height"], photos[sha]["width"]) for sha in shas], dtype=np.int64
        ).reshape(len(shas), 2)
        self._entries = [photos[sha] for sha in shas]
        #: (N, L, 2) height and width of every photo's pyramid levels
        self.pyramid_shapes: np.ndarray = np.array(
            [photos[sha]["shapes"] for sha in shas], dtype=np.int64
        ).reshape(len(shas), len(self.pyramid_sides), 2)
        self._all_names = [photos[sha]["names"] for sha in shas]
        self._sources = {name: entry["source"] for name, entry in files.items()}
        self._segments = segments
        self._index = {sha: i for i, sha in enumerate(shas)}
        self._content: dict[int, np.ndarray] = {}
        #: photos whose stored content map is missing or outdated (see :meth:`content`)
        self.content_missing: int = sum(
            photos[sha].get("content", 0) < CONTENT_VERSION for sha in shas)

    @classmethod
    def open(cls, path: str | os.PathLike[str]) -> Library:
        """Load the store at ``path``: manifest, all histograms, memory-mapped segments.

        Raises
        ------
        StoreNotFoundError
            No store there, or one with no photo.
        StoreError
            Unreadable or of another format version.
        """
        root = Path(path)
        for attempt in range(3):
            manifest = _read_manifest(root)
            try:
                return cls._load(root, manifest)
            except FileNotFoundError:
                # A writer compacted segments between our manifest read and open: retry.
                if attempt == 2:
                    raise
        raise AssertionError("unreachable")  # pragma: no cover

    @classmethod
    def _load(cls, root: Path, manifest: Mapping[str, Any]) -> Library:
        photos = manifest["photos"]
        shas = sorted(sha for sha, entry in photos.items() if entry["names"])
        if not shas:
            msg = f"the photo store at {root} holds no photos: run `photocollage index`"
            raise StoreNotFoundError(msg)
        used = sorted({photos[sha]["segment"] for sha in shas})
        segments: dict[str, np.ndarray] = {}
        hists = []
        base: dict[str, int] = {}
        rows = 0
        for seg in used:
            bin_path, hist_path = _segment_paths(root, seg)
            segments[seg] = np.asarray(np.memmap(bin_path, dtype=np.uint8, mode="r"))
            hist = np.load(hist_path, mmap_mode="r")
            base[seg] = rows
            rows += hist.shape[0]
            hists.append(hist)
        order = np.fromiter(
            (base[photos[sha]["segment"]] + photos[sha]["row"] for sha in shas),
            dtype=np.int64, count=len(shas),
        )
        hist = np.concatenate(hists, axis=0)[order].astype(np.float32, copy=False)
        return cls(root, manifest, shas, segments, hist)

    def __len__(self) -> int:
        return len(self.sha256)

    def __repr__(self) -> str:
        return f"Library({str(self.root)!r}, {len(self)} photos)"

    def _check(self, i: int) -> int:
        if not -len(self) <= i < len(self):
            msg = f"photo index {i} out of range for a library of {len(self)}"
            raise IndexError(msg)
        return i % len(self)

    def index_of(self, sha256: str) -> int:
        """Index of the photo with this content hash (KeyError if not stored)."""
        return self._index[sha256]

    def features_u8(self, i: int, level: int) -> np.ndarray:
        """Quantised ``(h, w, 4)`` uint8 Y, I, Q, tau of photo ``i`` at pyramid ``level``
        (0 = largest), a read-only view into the memory-mapped segment."""
        entry = self._entries[self._check(i)]
        if not 0 <= level < len(entry["shapes"]):
            msg = f"pyramid level must be in [0, {len(entry['shapes'])}), got {level}"
            raise IndexError(msg)
        levels = _levels(self._segments[entry["segment"]], entry["offset"],
                         entry["shapes"][:level + 1])
        return levels[level]

    def features(self, i: int, level: int) -> np.ndarray:
        """Dequantised ``(h, w, 4)`` float32 Y, I, Q, tau of photo ``i`` at ``level``."""
        return dequantise(self.features_u8(i, level))

    def content(self, i: int) -> np.ndarray:
        """``(h, w)`` uint8 content map of photo ``i`` (:mod:`worker.engine.content`).

        A photo indexed before content maps existed (``content_missing``; the next
        ``photocollage index`` or reindex upgrades the store) gets one computed
        from its preview, without face detection.
        """
        i = self._check(i)
        found = self._content.get(i)
        if found is None:
            entry = self._entries[i]
            path = photo_file(self.root, self.sha256[i], "content")
            if entry.get("content", 0) >= CONTENT_VERSION:
                found = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
            if found is None:
                found = content_map(self.preview_pixels(i))
            self._content[i] = found
        return found

    def faces(self, i: int) -> np.ndarray:
        """``(K, 4)`` float32 face boxes ``(r0, c0, r1, c1)`` of photo ``i`` in fractions
        of its height and width (none when its content map is missing)."""
        boxes = self._entries[self._check(i)].get("faces", [])
        return np.asarray(boxes, dtype=np.float32).reshape(-1, 4)

    def thumbnail_path(self, i: int) -> Path:
        """The photo's 256-px thumbnail JPEG."""
        return photo_file(self.root, self.sha256[self._check(i)], "thumb")

    def preview_path(self, i: int) -> Path:
        """The photo's 768-px preview JPEG (working resolution for compositing)."""
        return photo_file(self.root, self.sha256[self._check(i)], "preview")

    def preview(self, i: int) -> np.ndarray:
        """The preview decoded to ``(M, N, 3)`` float32 RGB in [0, 1]."""
        return read_image(self.preview_path(i))

    def preview_pixels(self, i: int) -> np.ndarray:
        """The preview's 8-bit pixels, ``(M, N, 3)`` uint8 RGB: :meth:`preview` is exactly
        ``preview_pixels(i) * (1 / 255)`` in float32, for a quarter of its memory and
        without the conversion (issue 15)."""
        return decode_image(self.preview_path(i), as_uint8=True).pixels

    def missing_map(self, name: str) -> list[int]:
        """Indices of the photos without the per-photo map ``name`` (see :class:`StoreWriter`)."""
        return [i for i, entry in enumerate(self._entries) if name not in entry.get("maps", {})]

    def map_path(self, i: int, name: str) -> Path:
        """The file of photo ``i``'s map ``name`` (e.g. ``"sift"``)."""
        return photo_file(self.root, self.sha256[self._check(i)], name)

    def all_names(self, i: int) -> list[str]:
        """Every file name indexed with this photo's content (sorted)."""
        return list(self._all_names[self._check(i)])

    def source_path(self, i: int) -> Path | None:
        """The original file, if one of its indexed names still exists on disk."""
        for name in self._all_names[self._check(i)]:
            source = self._sources.get(name)
            if source and os.path.exists(source):
                return Path(source)
        return None
