"""What a library photo shows, and where: its content map and faces (issue 14).

The thesis keeps photos discernible through ``s_roi`` and a centre bias only
(ALGORITHM.md section 4) and names, among its weaknesses (section 9), tiles
cut from "purely textured, uninteresting regions" and faces cut by tile
boundaries. This module describes each photo once, at index time, so that
matching can prefer crops that show the photo's subject:

- :func:`keypoint_density`: how distinctive each region is, the local density
  of the photo's SIFT keypoints (the ones recognition matches, computed once at
  index time): a flat sky, haze, an out-of-focus corner or a repetitive texture
  has few, a face, a building or an animal many. The scale is absolute, so a
  photo with few distinctive points is low everywhere;
- :func:`structure_map`: the local density of multi-scale gradient energy, used
  for the TARGET's structure under a tile (:func:`worker.engine.matching.content_gain`);
- :func:`saliency_map`: where the subject is, OpenCV's spectral-residual
  static saliency (opencv-contrib ``cv2.saliency``), relative to the photo;
- :func:`detect_faces`: human (frontal, profile) and cat faces with the Haar
  cascades OpenCV ships in ``cv2.data``;
- :func:`content_map`: the three combined into one uint8 map in [0, 255],
  stored beside the pyramid (:data:`CONTENT_SIDE` long side).

Everything here is pure numpy/OpenCV: image in, arrays out.
"""

from __future__ import annotations

import functools
import os

import cv2
import numpy as np

from .recognition import photo_features

__all__ = [
    "CONTENT_SIDE",
    "CONTENT_VERSION",
    "content_map",
    "detect_faces",
    "keypoint_density",
    "merge_boxes",
    "saliency_map",
    "structure_map",
]

#: Long side of the stored content map (the pyramid's middle level).
CONTENT_SIDE = 128
#: Bumped whenever the map's definition changes (stores are upgraded).
#: 1: gradient structure x saliency; 2: keypoint density x saliency.
CONTENT_VERSION = 2
#: Keypoints per photo area (the density, were it uniform over the photo) at which a
#: region is ~63% distinctive: a tile showing a quarter of such a region holds about
#: 40 of the photo's keypoints, several times what recognition needs to verify it.
KEYPOINT_DENSITY = 150.0
#: Spread of each keypoint over the map, in shares of its long side.
KEYPOINT_SPREAD = 1.0 / 16.0
#: Gradient energy (Y units per pixel at CONTENT_SIDE) where structure is ~63% of full.
STRUCTURE_SCALE = 0.06
#: Faces smaller than this share of the photo's short side are ignored.
MIN_FACE = 0.06
#: Long side at which faces are detected (a face of MIN_FACE is still >= 16 px).
FACE_SIDE = 400


def _grey(rgb8: np.ndarray) -> np.ndarray:
    if rgb8.ndim != 3 or rgb8.shape[2] != 3 or rgb8.dtype != np.uint8 or rgb8.size == 0:
        msg = f"expected a non-empty (M, N, 3) uint8 RGB image, got {rgb8.shape} {rgb8.dtype}"
        raise ValueError(msg)
    return cv2.cvtColor(rgb8, cv2.COLOR_RGB2GRAY)


def structure_map(y: np.ndarray) -> np.ndarray:
    """``(M, N)`` float32 in [0, 1): local structure of luminance ``y`` in [0, 1].

    The gradient magnitude at scales 1, 2 and 4 px (the edge-weight sum of thesis
    eq 5.1 without its texture removal: texture is content too), averaged over a
    window of about 1/16 of the long side, mapped by ``1 - exp(-g / STRUCTURE_SCALE)``.
    """
    y = np.ascontiguousarray(y, dtype=np.float32)
    energy = np.zeros_like(y)
    for sigma in (1.0, 2.0, 4.0):
        smooth = cv2.GaussianBlur(y, (0, 0), sigma)
        gx = cv2.Sobel(smooth, cv2.CV_32F, 1, 0, ksize=3, scale=0.125)
        gy = cv2.Sobel(smooth, cv2.CV_32F, 0, 1, ksize=3, scale=0.125)
        energy += np.sqrt(gx * gx + gy * gy) * sigma
    energy /= 3.0
    window = max(1.0, max(y.shape) / 32.0)
    local = cv2.GaussianBlur(energy, (0, 0), window)
    return (1.0 - np.exp(-local / STRUCTURE_SCALE)).astype(np.float32)


def keypoint_density(points: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """``(h, w)`` float32 in [0, 1): how distinctive each region of a photo is.

    ``points`` are the photo's SIFT keypoints (``PhotoFeatures.points``: rows and
    columns in units of its long side). Their count per cell of a ``shape`` grid,
    spread by a Gaussian of :data:`KEYPOINT_SPREAD` of the long side and scaled to
    keypoints per photo area ``d``, gives ``1 - exp(-d / KEYPOINT_DENSITY)``.
    SIFT points are where a photo can be told from every other (blobs and corners
    at every scale, not flat areas or a texture repeating itself), so the map says
    where a tile cut from the photo can be recognised (issue 14's measure counts
    a tile as recognised when such points are found again).
    """
    h, w = shape
    if h < 1 or w < 1:
        msg = f"shape must be positive, got {shape}"
        raise ValueError(msg)
    side = max(h, w)
    points = np.asarray(points, np.float32)
    if points.ndim != 2 or points.shape[1] < 2:
        msg = f"points must be an (n, >= 2) array of rows and columns, got {points.shape}"
        raise ValueError(msg)
    rows = np.clip((points[:, 0] * side).astype(np.int64), 0, h - 1)
    cols = np.clip((points[:, 1] * side).astype(np.int64), 0, w - 1)
    count = np.bincount(rows * w + cols, minlength=h * w).astype(np.float32).reshape(h, w)
    # reflected borders: a keypoint near the edge counts wholly, as inside
    density = cv2.GaussianBlur(count, (0, 0), side * KEYPOINT_SPREAD) * np.float32(h * w)
    return (1.0 - np.exp(-density / KEYPOINT_DENSITY)).astype(np.float32)


def saliency_map(y: np.ndarray) -> np.ndarray:
    """``(M, N)`` float32 in [0, 1]: spectral-residual saliency, 1 at the photo's peak."""
    detector = cv2.saliency.StaticSaliencySpectralResidual_create()
    ok, sal = detector.computeSaliency(np.ascontiguousarray(y, dtype=np.float32))
    if not ok:  # pragma: no cover - OpenCV reports failure only for empty input
        return np.zeros(y.shape, np.float32)
    sal = cv2.resize(sal.astype(np.float32), (y.shape[1], y.shape[0]))
    sal = cv2.GaussianBlur(sal, (0, 0), max(1.0, max(y.shape) / 24.0))
    peak = float(sal.max())
    return sal / peak if peak > 0 else sal


@functools.cache
def _cascades() -> tuple[cv2.CascadeClassifier, ...]:
    names = ("haarcascade_frontalface_alt2.xml", "haarcascade_frontalcatface_extended.xml")
    return tuple(cv2.CascadeClassifier(os.path.join(cv2.data.haarcascades, n)) for n in names)


def detect_faces(rgb8: np.ndarray) -> np.ndarray:
    """``(K, 4)`` float32 face boxes ``(r0, c0, r1, c1)`` in fractions of the photo's
    height and width: human frontal faces and cat faces (OpenCV's Haar cascades
    ``frontalface_alt2``, the one with the fewest false alarms on our photos, and
    ``frontalcatface_extended``), run at :data:`FACE_SIDE` px, overlapping
    detections merged, boxes grown by 15% to include hair and ears.
    """
    grey = _grey(rgb8)
    scale = FACE_SIDE / max(grey.shape)
    if scale < 1:
        grey = cv2.resize(grey, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    grey = cv2.equalizeHist(grey)
    h, w = grey.shape
    side = max(16, round(MIN_FACE * min(h, w)))
    boxes = []
    for cascade in _cascades():
        found = cascade.detectMultiScale(grey, scaleFactor=1.15, minNeighbors=5,
                                         minSize=(side, side))
        boxes.extend(tuple(int(v) for v in box) for box in np.reshape(found, (-1, 4)))
    if not boxes:
        return np.zeros((0, 4), np.float32)
    merged = merge_boxes(np.array([(y, x, y + bh, x + bw) for x, y, bw, bh in boxes], float))
    grow = 0.15 * (merged[:, 2:] - merged[:, :2])
    merged[:, :2] -= grow
    merged[:, 2:] += grow
    scale = np.array([h, w, h, w], float)
    return np.clip(merged / scale, 0.0, 1.0).astype(np.float32)


def merge_boxes(boxes: np.ndarray) -> np.ndarray:
    """Union of (r0, c0, r1, c1) boxes that overlap, repeated until none does (float
    array in, float array out; boxes that only touch stay apart)."""
    boxes = boxes.copy()
    merged = True
    while merged and len(boxes) > 1:
        merged = False
        lo = np.maximum(boxes[:, None, :2], boxes[None, :, :2])
        hi = np.minimum(boxes[:, None, 2:], boxes[None, :, 2:])
        overlap = np.all(hi > lo, axis=2)
        np.fill_diagonal(overlap, False)
        if overlap.any():
            i, j = map(int, np.argwhere(overlap)[0])
            boxes[i, :2] = np.minimum(boxes[i, :2], boxes[j, :2])
            boxes[i, 2:] = np.maximum(boxes[i, 2:], boxes[j, 2:])
            boxes = np.delete(boxes, j, axis=0)
            merged = True
    return boxes


def content_map(rgb8: np.ndarray, faces: np.ndarray | None = None,
                *, keypoints: np.ndarray | None = None, side: int = CONTENT_SIDE) -> np.ndarray:
    """``(h, w)`` uint8 content of a photo at long side ``side``: what a tile keeps of it.

    ``distinctiveness * (0.6 + 0.4 * saliency)``: the keypoint density
    (:func:`keypoint_density` of ``keypoints``, the photo's SIFT points; detected
    on ``rgb8`` when not given) says a region can be recognised at all, saliency
    which of the distinctive regions is the subject; face boxes (fractions,
    :func:`detect_faces`) are set to the maximum.
    """
    grey = _grey(rgb8)
    h, w = grey.shape
    scale = side / max(h, w)
    shape = (max(1, round(w * scale)), max(1, round(h * scale)))
    y = cv2.resize(grey, shape, interpolation=cv2.INTER_AREA).astype(np.float32) / 255.0
    if keypoints is None:
        keypoints = photo_features(rgb8).points
    content = keypoint_density(keypoints, y.shape) * (0.6 + 0.4 * saliency_map(y))
    if faces is not None and len(faces):
        rows, cols = y.shape
        for r0, c0, r1, c1 in np.asarray(faces, float):
            content[int(r0 * rows):int(np.ceil(r1 * rows)),
                    int(c0 * cols):int(np.ceil(c1 * cols))] = 1.0
    return np.clip(np.rint(content * 255.0), 0, 255).astype(np.uint8)
