"""Can a tile's source photo be found again from what the tile shows? (issue 14, item 1)

Library side (index time): every photo's SIFT keypoints and descriptors
(:func:`photo_features`, ``cv2.SIFT_create``), computed on its stored preview
JPEG (:data:`~worker.engine.descriptors.PREVIEW_SIDE` px on the long side, so a
store indexed by an older version is upgraded from its previews alone and gets
the same features), the :data:`MAX_KEYPOINTS` strongest kept, positions and
sizes in units of the preview's long side. :func:`encode_features` /
:func:`decode_features` are the per-photo file of the store (``<sha>.sift.npz``).

Collage side: :class:`FeatureIndex` is ONE FLANN index
(``cv2.FlannBasedMatcher``, randomised kd-trees) over the descriptors of every
photo of a library, built once per store version (:meth:`FeatureIndex.for_library`
keeps the last one). :func:`recognise_tiles` extracts the SIFT features of a
print-size rendering, gives each keypoint to the tile under it (the tile's mask:
what OpenCV's ``mask`` argument does per tile, in one pass), matches them
(k = 2, Lowe's ratio test :data:`RATIO`), counts votes per (tile, photo), and
calls a tile *recognised* when its true photo has strictly more votes than any
other and a RANSAC similarity (``cv2.estimateAffinePartial2D``) between the
tile's keypoints and the photo's verifies at least :data:`MIN_INLIERS` matches
(distinct photo keypoints).
"""

from __future__ import annotations

import io
import os
import threading
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from worker.engine._checks import check_shape
from worker.engine.library import PhotoLibrary

__all__ = [
    "MAP_NAME",
    "MAX_KEYPOINTS",
    "MIN_INLIERS",
    "RATIO",
    "SIFT_VERSION",
    "FeatureIndex",
    "MissingFeaturesError",
    "PhotoFeatures",
    "TileRecognition",
    "decode_features",
    "encode_features",
    "features_of_jpeg",
    "photo_features",
    "read_features",
    "recognise_tiles",
]

#: The store's name for the per-photo SIFT file and its descriptor version
#: (bump it when what :func:`photo_features` computes changes: stores are then upgraded).
MAP_NAME = "sift"
SIFT_VERSION = 1
#: Keypoints kept per library photo (the strongest by response).
MAX_KEYPOINTS = 600
#: Lowe's ratio test: nearest distance below this share of the second nearest.
RATIO = 0.75
#: Verified matches a recognised tile needs.
MIN_INLIERS = 8
#: RANSAC tolerance in pixels of the coarser of the two images.
REPROJECTION_PX = 3.0
# FLANN: randomised kd-trees (FLANN_INDEX_KDTREE = 1), leaves checked per query.
_FLANN_INDEX = {"algorithm": 1, "trees": 4}
_FLANN_SEARCH = {"checks": 64}
_DESCRIPTOR_SIZE = 128


class MissingFeaturesError(RuntimeError):
    """The photo store has no SIFT features for some photos (indexed by an older version)."""


@dataclass(frozen=True, slots=True, eq=False)
class PhotoFeatures:
    """SIFT features of one image.

    Attributes
    ----------
    points : (n, 4) float32 ndarray
        Row, column and size of each keypoint in units of the image's long side
        (so both coordinates lie in [0, 1]), and its angle in degrees.
    descriptors : (n, 128) uint8 ndarray
        SIFT descriptors (OpenCV's are integers in [0, 255]).
    side : int
        Long side in pixels of the image they were computed on.
    """

    points: np.ndarray
    descriptors: np.ndarray
    side: int

    def __len__(self) -> int:
        return int(self.points.shape[0])


def _gray(image: np.ndarray) -> np.ndarray:
    """uint8 luminance of an ``(M, N, 3)`` RGB image (uint8, or float in [0, 1])."""
    if image.ndim != 3 or image.shape[2] != 3 or image.shape[0] == 0 or image.shape[1] == 0:
        msg = f"expected a non-empty (M, N, 3) RGB image, got shape {image.shape}"
        raise ValueError(msg)
    if image.dtype != np.uint8:
        image = np.clip(np.asarray(image, np.float32) * 255.0 + 0.5, 0, 255).astype(np.uint8)
    return cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_RGB2GRAY)


def _detect(gray: np.ndarray, limit: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """SIFT on a uint8 image: ``(n, 2)`` (x, y) positions, ``(n, 2)`` size and angle, and
    ``(n, 128)`` uint8 descriptors; the ``limit`` strongest if ``limit`` > 0."""
    sift = cv2.SIFT_create(nfeatures=limit)
    keypoints, descriptors = sift.detectAndCompute(gray, None)
    if descriptors is None or not keypoints:
        return (np.zeros((0, 2), np.float32), np.zeros((0, 2), np.float32),
                np.zeros((0, _DESCRIPTOR_SIZE), np.uint8))
    xy = cv2.KeyPoint_convert(keypoints).astype(np.float32).reshape(-1, 2)
    extra = np.array([(k.size, k.angle, k.response) for k in keypoints], np.float32)
    if limit and len(keypoints) > limit:  # retainBest keeps ties: cut to the limit exactly
        keep = np.sort(np.argsort(-extra[:, 2], kind="stable")[:limit])
        xy, extra, descriptors = xy[keep], extra[keep], descriptors[keep]
    # OpenCV's float descriptors hold integers in [0, 255]: uint8 keeps them exactly
    return xy, extra[:, :2], np.clip(np.rint(descriptors), 0, 255).astype(np.uint8)


def photo_features(image: np.ndarray, *, limit: int = MAX_KEYPOINTS) -> PhotoFeatures:
    """The SIFT features of a library photo (``(M, N, 3)`` RGB, uint8 or float in [0, 1]),
    at most ``limit`` (the strongest by response)."""
    if limit < 1:
        msg = f"limit must be >= 1, got {limit}"
        raise ValueError(msg)
    gray = _gray(image)
    side = int(max(gray.shape))
    xy, extra, descriptors = _detect(gray, limit)
    points = np.column_stack([xy[:, 1], xy[:, 0], extra[:, 0]]) / np.float32(side)
    points = np.column_stack([points, extra[:, 1]]).astype(np.float32).reshape(-1, 4)
    return PhotoFeatures(points, descriptors, side)


def features_of_jpeg(data: bytes) -> PhotoFeatures:
    """:func:`photo_features` of an encoded image (a store's preview JPEG)."""
    buffer = np.frombuffer(data, np.uint8)
    decoded = cv2.imdecode(buffer, cv2.IMREAD_COLOR) if buffer.size else None
    if decoded is None:
        msg = "the image cannot be decoded"
        raise ValueError(msg)
    return photo_features(cv2.cvtColor(decoded, cv2.COLOR_BGR2RGB))


def encode_features(features: PhotoFeatures) -> bytes:
    """The bytes of a per-photo ``.sift.npz`` file."""
    buffer = io.BytesIO()
    np.savez(buffer, points=features.points.astype(np.float32),
             descriptors=features.descriptors.astype(np.uint8),
             side=np.array(features.side, np.int64), version=np.array(SIFT_VERSION, np.int64))
    return buffer.getvalue()


def decode_features(source: str | os.PathLike[str] | bytes) -> PhotoFeatures:
    """Read a ``.sift.npz`` file (path or bytes); ValueError if it is not one."""
    handle = io.BytesIO(source) if isinstance(source, bytes) else Path(source)
    try:
        with np.load(handle, allow_pickle=False) as data:
            points = data["points"].astype(np.float32)
            descriptors = data["descriptors"].astype(np.uint8)
            side = int(data["side"])
    except (KeyError, ValueError, EOFError, OSError) as exc:
        if isinstance(exc, FileNotFoundError):
            raise
        msg = f"not a SIFT feature file: {exc}"
        raise ValueError(msg) from exc
    if (points.ndim != 2 or points.shape[1] != 4 or descriptors.shape
            != (points.shape[0], _DESCRIPTOR_SIZE)):
        msg = f"bad SIFT feature shapes {points.shape} and {descriptors.shape}"
        raise ValueError(msg)
    return PhotoFeatures(points, descriptors, side)


# --------------------------------------------------------------------------- the index


def read_features(library: PhotoLibrary, i: int) -> PhotoFeatures:
    """Photo ``i``'s stored SIFT features (:class:`MissingFeaturesError` when unreadable)."""
    path = library.map_path(i, MAP_NAME)
    try:
        return decode_features(path)
    except (OSError, ValueError) as exc:
        msg = (f"the SIFT features of {library.names[i]} ({path}) cannot be read: {exc}; "
               "run `photocollage index` on the store again")
        raise MissingFeaturesError(msg) from exc


class FeatureIndex:
    """One FLANN index over the SIFT descriptors of every photo of a library.

    ``features[i]`` are photo ``i``'s (library order); photos without keypoints
    take part in nothing.
    """

    _cached: tuple[tuple[str, int], FeatureIndex] | None = None

    def __init__(self, features: Sequence[PhotoFeatures]) -> None:
        self.features = list(features)
        self._photo_of = np.array([i for i, f in enumerate(self.features) if len(f)], np.int64)
        self.matcher = cv2.FlannBasedMatcher(_FLANN_INDEX, _FLANN_SEARCH)
        self._lock = threading.Lock()  # one search at a time (OpenCV's matcher keeps state)
        if self._photo_of.size:
            self.matcher.add([self.features[i].descriptors.astype(np.float32)
                              for i in self._photo_of])
            self.matcher.train()

    def __len__(self) -> int:
        return len(self.features)

    @classmethod
    def for_library(cls, library: PhotoLibrary) -> FeatureIndex:
        """The index of a :class:`~worker.engine.store.Library`, cached for the last store
        version asked for. Raises :class:`MissingFeaturesError` if photos lack features."""
        from .store import manifest_version

        key = (str(Path(library.root).resolve()), manifest_version(library.root))
        if cls._cached is not None and cls._cached[0] == key:
            return cls._cached[1]
        missing = library.missing_map(MAP_NAME)
        if library.map_versions.get(MAP_NAME) != SIFT_VERSION:
            missing = list(range(len(library)))
        if missing:
            msg = (f"the photo store at {library.root} has no SIFT features for {len(missing)} "
                   f"of its {len(library)} photos (indexed by an older version): run "
                   "`photocollage index` on it again, which computes only the missing ones")
            raise MissingFeaturesError(msg)
        index = cls([read_features(library, i) for i in range(len(library))])
        cls._cached = (key, index)
        return index

    def match(self, descriptors: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Matches passing the ratio test: query rows, library photos, their keypoints."""
        empty = np.zeros(0, np.int64)
        if descriptors.shape[0] == 0 or self._photo_of.size == 0:
            return empty, empty, empty
        with self._lock:
            pairs = self.matcher.knnMatch(np.ascontiguousarray(descriptors, np.float32), k=2)
        good = [(m[0].queryIdx, m[0].imgIdx, m[0].trainIdx) for m in pairs
                if len(m) == 2 and m[0].distance < RATIO * m[1].distance]
        if not good:
            return empty, empty, empty
        query, image, train = np.array(good, np.int64).T
        return query, self._photo_of[image], train


# --------------------------------------------------------------------------- tiles


@dataclass(frozen=True, slots=True)
class TileRecognition:
    """Per tile (``K`` of them): ``keypoints`` inside it, ``votes`` for its true photo,
    ``best_other`` the most votes any other photo got (and ``other_photo`` which, -1 if
    none), ``inliers`` verified by RANSAC (0 when not tried), ``recognised``."""

    keypoints: np.ndarray
    votes: np.ndarray
    best_other: np.ndarray
    other_photo: np.ndarray
    inliers: np.ndarray
    recognised: np.ndarray


def _votes(tile_of_match: np.ndarray, photo: np.ndarray, photo_ids: np.ndarray,
           count: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Votes of each tile's true photo, the most of any other photo, and which photo."""
    n_photos = int(max(photo.max(initial=0), photo_ids.max(initial=0))) + 1
    keys, counts = np.unique(tile_of_match * n_photos + photo, return_counts=True)
    tiles, photos = keys // n_photos, keys % n_photos
    true = photos == photo_ids[tiles]
    votes = np.zeros(count, np.int64)
    votes[tiles[true]] = counts[true]
    best_other = np.zeros(count, np.int64)
    other_photo = np.full(count, -1, np.int64)
    others = np.flatnonzero(~true)
    # the most voted other photo per tile: sort by (tile, votes), keep each tile's last
    order = others[np.lexsort((counts[others], tiles[others]))]
    last = order[np.r_[tiles[order][1:] != tiles[order][:-1], True]] if order.size else order
    best_other[tiles[last]] = counts[last]
    other_photo[tiles[last]] = photos[last]
    return votes, best_other, other_photo


def _verified(tile_xy: np.ndarray, photo_xy: np.ndarray, train: np.ndarray,
              tolerance: float) -> int:
    """Distinct photo keypoints among the RANSAC inliers of a similarity photo -> tile."""
    if len(np.unique(train)) < MIN_INLIERS:
        return 0
    _, inliers = cv2.estimateAffinePartial2D(
        photo_xy.astype(np.float32), tile_xy.astype(np.float32), method=cv2.RANSAC,
        ransacReprojThreshold=tolerance, maxIters=2000, confidence=0.995)
    if inliers is None:
        return 0
    return int(np.unique(train[inliers.ravel().astype(bool)]).size)


def recognise_tiles(
    image: np.ndarray,
    labels: np.ndarray,
    photo_ids: np.ndarray,
    index: FeatureIndex,
    *,
    shown_sides: np.ndarray,
) -> TileRecognition:
    """Which tiles of a rendering show a photo that can be found again (module docstring).

    Parameters
    ----------
    image : (M', N', 3) ndarray
        The rendering (uint8, or float in [0, 1]), e.g. the print at 3x the working size.
    labels : (M, N) int ndarray
        The tile owning each working pixel, in ``[0, K)``; resampled to ``image``.
    photo_ids : (K,) int ndarray
        The library photo (index into ``index``) each tile was cut from.
    index : FeatureIndex
        The library's features.
    shown_sides : (K,) float ndarray
        The long side, in pixels of ``image``, at which each tile's photo is placed
        (sets the RANSAC tolerance: :data:`REPROJECTION_PX` pixels of the coarser image).
    """
    photo_ids = np.asarray(photo_ids, np.int64)
    count = photo_ids.size
    if labels.ndim != 2 or labels.size == 0 or labels.min() < 0 or labels.max() >= count:
        msg = f"labels must be a non-empty (M, N) map into {count} tiles"
        raise ValueError(msg)
    if photo_ids.size and (photo_ids.min() < 0 or photo_ids.max() >= len(index)):
        msg = f"photo_ids must index the {len(index)} photos of the feature index"
        raise ValueError(msg)
    shown_sides = np.asarray(shown_sides, np.float64)
    check_shape(shown_sides, "shown_sides", (count,))
    gray = _gray(image)
    xy, _, descriptors = _detect(gray)
    rows = np.clip((xy[:, 1] * labels.shape[0] / gray.shape[0]).astype(np.int64), 0,
                   labels.shape[0] - 1)
    cols = np.clip((xy[:, 0] * labels.shape[1] / gray.shape[1]).astype(np.int64), 0,
                   labels.shape[1] - 1)
    tile_of = labels[rows, cols].astype(np.int64)
    keypoints = np.bincount(tile_of, minlength=count)
    query, photo, train = index.match(descriptors)
    votes, best_other, other_photo = _votes(tile_of[query], photo, photo_ids, count)
    inliers = np.zeros(count, np.int64)
    for k in np.flatnonzero((votes > best_other) & (votes >= MIN_INLIERS)):
        chosen = (tile_of[query] == k) & (photo == photo_ids[k])
        source = index.features[photo_ids[k]]
        # photo keypoints in pixels of the photo as placed in the rendering, (x, y)
        photo_xy = source.points[train[chosen]][:, 1::-1] * shown_sides[k]
        tolerance = REPROJECTION_PX * max(1.0, shown_sides[k] / source.side)
        inliers[k] = _verified(xy[query[chosen]], photo_xy, train[chosen], tolerance)
    recognised = (votes > best_other) & (inliers >= MIN_INLIERS)
    return TileRecognition(keypoints, votes, best_other, other_photo, inliers, recognised)
