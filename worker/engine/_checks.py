"""Argument checks shared by :mod:`worker.engine.seams` and :mod:`worker.engine.compositing`.

Placed photos (thesis chapter 5): photo ``k`` is an ``(h_k, w_k, 3)`` RGB image whose
top-left pixel lands on collage pixel ``offsets[k] = (row, col)``. Boxes are
``(r0, c0, r1, c1)`` with exclusive ends.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["check_finite_real", "check_image_2d", "check_labels", "check_placements", "clip_box"]


def check_image_2d(image: np.ndarray, name: str) -> np.ndarray:
    image = np.asarray(image)
    if image.ndim != 2:
        msg = f"{name} must be a 2-D (H, W) array, got shape {image.shape}"
        raise ValueError(msg)
    if image.size == 0:
        msg = f"{name} is empty"
        raise ValueError(msg)
    return image


def check_finite_real(image: np.ndarray, name: str) -> None:
    if image.dtype.kind not in "biuf":
        msg = f"{name} must be a real array, got dtype {image.dtype}"
        raise ValueError(msg)
    if not np.all(np.isfinite(image)):
        msg = f"{name} must be finite"
        raise ValueError(msg)


def check_labels(labels: np.ndarray, name: str = "labels") -> np.ndarray:
    labels = check_image_2d(labels, name)
    if labels.dtype.kind not in "iu":
        msg = f"{name} must be an integer array, got dtype {labels.dtype}"
        raise ValueError(msg)
    return labels


def check_placements(
    photos: Sequence[np.ndarray], offsets: np.ndarray
) -> tuple[list[np.ndarray], np.ndarray]:
    photos = list(photos)
    for k, photo in enumerate(photos):
        if photo.ndim != 3 or photo.shape[2] != 3 or photo.shape[0] == 0 or photo.shape[1] == 0:
            msg = f"photos[{k}] must be a non-empty (h, w, 3) RGB image, got shape {photo.shape}"
            raise ValueError(msg)
    offsets = np.asarray(offsets)
    if offsets.shape != (len(photos), 2):
        msg = f"offsets must have shape ({len(photos)}, 2) (one per photo), got {offsets.shape}"
        raise ValueError(msg)
    if offsets.size and not np.array_equal(offsets, np.round(offsets)):
        msg = "offsets must be integer (row, col) positions"
        raise ValueError(msg)
    return photos, offsets.astype(np.int64)


def clip_box(
    box: tuple[int, int, int, int], shape: tuple[int, int]
) -> tuple[int, int, int, int]:
    r0, c0, r1, c1 = box
    return max(r0, 0), max(c0, 0), min(r1, shape[0]), min(c1, shape[1])
