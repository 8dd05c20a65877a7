"""Argument checks shared by the engine's modules (one home, one wording per check).

Placed photos (thesis chapter 5): photo ``k`` is an ``(h_k, w_k, 3)`` RGB image whose
top-left pixel lands on collage pixel ``offsets[k] = (row, col)``. Boxes are
``(r0, c0, r1, c1)`` with exclusive ends.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import DTypeLike

__all__ = [
    "check_count",
    "check_finite_real",
    "check_float_rgb",
    "check_float_rgb_pair",
    "check_image_2d",
    "check_labels",
    "check_map",
    "check_non_negative",
    "check_placements",
    "check_positive",
    "check_radii",
    "check_regions",
    "check_rgb",
    "check_rgb_pair",
    "check_same_shape",
    "check_shape",
    "check_texture_radius",
    "check_unit",
    "clip_box",
]


# --------------------------------------------------------------------------- images


def check_image_2d(image: np.ndarray, name: str, dtype: DTypeLike | None = None) -> np.ndarray:
    """A non-empty 2-D array (converted to ``dtype`` when given)."""
    image = np.asarray(image)
    if image.ndim != 2:
        msg = f"{name} must be a 2-D (H, W) array, got shape {image.shape}"
        raise ValueError(msg)
    if image.size == 0:
        msg = f"{name} is empty"
        raise ValueError(msg)
    return image if dtype is None else np.asarray(image, dtype=dtype)


def check_rgb(image: np.ndarray, name: str = "image", *, allow_empty: bool = False) -> np.ndarray:
    """An ``(M, N, 3)`` image, non-empty unless ``allow_empty``."""
    image = np.asarray(image)
    if image.ndim != 3 or image.shape[2] != 3:
        msg = f"{name} must be an (M, N, 3) RGB image, got shape {image.shape}"
        raise ValueError(msg)
    if not allow_empty and (image.shape[0] == 0 or image.shape[1] == 0):
        msg = f"{name} is empty"
        raise ValueError(msg)
    return image


def check_float_rgb(image: np.ndarray, name: str) -> np.ndarray:
    """A finite float ``(M, N, 3)`` image of at least 2 x 2 pixels, as contiguous float32."""
    image = check_rgb(image, name, allow_empty=True)
    if image.shape[0] < 2 or image.shape[1] < 2:
        msg = f"{name} must be at least 2 x 2 pixels, got shape {image.shape}"
        raise ValueError(msg)
    if not np.issubdtype(image.dtype, np.floating):
        msg = f"{name} must be a float image in [0, 1], got dtype {image.dtype}"
        raise ValueError(msg)
    if not np.isfinite(image).all():
        msg = f"{name} contains NaN or infinite values"
        raise ValueError(msg)
    return np.ascontiguousarray(image, dtype=np.float32)


def check_shape(array: np.ndarray, name: str, shape: tuple[int, ...], *,
                of: str | None = None) -> None:
    """``array.shape == shape``; ``of`` names where the shape comes from (``"canvas"``,
    ``"one per photo"``), said in brackets after it."""
    shape = tuple(int(s) for s in shape)
    if array.shape != shape:
        source = "" if of is None else f" ({of})"
        msg = f"{name} must have shape {shape}{source}, got {array.shape}"
        raise ValueError(msg)


def check_map(image: np.ndarray, name: str, shape: tuple[int, ...], *, of: str | None = None,
              dtype: DTypeLike | None = None) -> np.ndarray:
    """A :func:`check_image_2d` map of the given ``(H, W)`` (:func:`check_shape`)."""
    image = check_image_2d(image, name, dtype)
    check_shape(image, name, shape, of=of)
    return image


def check_same_shape(first: np.ndarray, second: np.ndarray, names: tuple[str, str]) -> None:
    if first.shape != second.shape:
        msg = (
            f"{names[0]} and {names[1]} must have the same shape, "
            f"got {first.shape} and {second.shape}"
        )
        raise ValueError(msg)


def check_rgb_pair(first: np.ndarray, second: np.ndarray, names: tuple[str, str]) -> None:
    """Two non-empty ``(M, N, 3)`` images of one shape."""
    check_rgb(first, names[0])
    check_rgb(second, names[1])
    check_same_shape(first, second, names)


def check_float_rgb_pair(
    first: np.ndarray, second: np.ndarray, names: tuple[str, str]
) -> tuple[np.ndarray, np.ndarray]:
    """Two :func:`check_float_rgb` images of one shape, as contiguous float32."""
    first_rgb = check_float_rgb(first, names[0])
    second_rgb = check_float_rgb(second, names[1])
    check_same_shape(first_rgb, second_rgb, names)
    return first_rgb, second_rgb


def check_finite_real(image: np.ndarray, name: str) -> None:
    if image.dtype.kind not in "biuf":
        msg = f"{name} must be a real array, got dtype {image.dtype}"
        raise ValueError(msg)
    if not np.all(np.isfinite(image)):
        msg = f"{name} must be finite"
        raise ValueError(msg)


def check_labels(
    labels: np.ndarray,
    name: str = "labels",
    *,
    shape: tuple[int, ...] | None = None,
    of: str | None = None,
    non_negative: bool = False,
) -> np.ndarray:
    """A non-empty 2-D integer label map; ``non_negative`` rejects the -1 of "no tile";
    ``shape`` and ``of`` as in :func:`check_shape`."""
    labels = check_image_2d(labels, name)
    if labels.dtype.kind not in "iu":
        msg = f"{name} must be an integer array, got dtype {labels.dtype}"
        raise ValueError(msg)
    if non_negative and labels.min() < 0:
        msg = f"{name} must be >= 0, got minimum {labels.min()}"
        raise ValueError(msg)
    if shape is not None:
        check_shape(labels, name, shape, of=of)
    return labels


# --------------------------------------------------------------------------- numbers


def check_positive(value: float, name: str) -> None:
    if not (np.isfinite(value) and value > 0):
        msg = f"{name} must be a finite number > 0, got {value!r}"
        raise ValueError(msg)


def check_non_negative(value: float, name: str) -> None:
    if not (np.isfinite(value) and value >= 0):
        msg = f"{name} must be a finite number >= 0, got {value!r}"
        raise ValueError(msg)


def check_unit(value: float, name: str) -> None:
    if not 0.0 <= value <= 1.0:
        msg = f"{name} must be in [0, 1], got {value!r}"
        raise ValueError(msg)


def check_count(value: int, name: str) -> int:
    """An integer >= 1 (a bool is not a count)."""
    if isinstance(value, bool) or int(value) != value or value < 1:
        msg = f"{name} must be an integer >= 1, got {value!r}"
        raise ValueError(msg)
    return int(value)


def check_texture_radius(texture_radius: int | None) -> None:
    if texture_radius is not None and not (
        isinstance(texture_radius, int | np.integer) and texture_radius >= 1
    ):
        msg = f"texture_radius must be an integer >= 1 or None, got {texture_radius!r}"
        raise ValueError(msg)


def check_radii(radii: Sequence[float]) -> np.ndarray:
    """Feather radii as a sorted array of distinct finite values > 0."""
    radii_array = np.asarray(radii, dtype=np.float64).ravel()
    if radii_array.size == 0 or not np.all(np.isfinite(radii_array)) or np.any(radii_array <= 0):
        msg = f"radii must be one or more finite values > 0, got {list(np.ravel(radii))}"
        raise ValueError(msg)
    return np.unique(radii_array)


# --------------------------------------------------------------------------- placements


def check_placements(
    photos: Sequence[np.ndarray], offsets: np.ndarray
) -> tuple[list[np.ndarray], np.ndarray]:
    photos = list(photos)
    for k, photo in enumerate(photos):
        if photo.ndim != 3 or photo.shape[2] != 3 or photo.shape[0] == 0 or photo.shape[1] == 0:
            msg = f"photos[{k}] must be a non-empty (h, w, 3) RGB image, got shape {photo.shape}"
            raise ValueError(msg)
    offsets = np.asarray(offsets)
    check_shape(offsets, "offsets", (len(photos), 2), of="one per photo")
    if offsets.size and not np.array_equal(offsets, np.round(offsets)):
        msg = "offsets must be integer (row, col) positions"
        raise ValueError(msg)
    return photos, offsets.astype(np.int64)


def check_regions(regions: Sequence[Sequence[int]] | np.ndarray, count: int) -> np.ndarray:
    """One integer ``(r0, c0, r1, c1)`` box per photo."""
    boxes = np.asarray(regions)
    if count == 0 and boxes.size == 0:
        return np.zeros((0, 4), dtype=np.int64)
    check_shape(boxes, "regions", (count, 4), of="one box per photo")
    if boxes.dtype.kind not in "biuf" or (
        boxes.size and not (np.all(np.isfinite(boxes)) and np.array_equal(boxes, np.round(boxes)))
    ):
        msg = "regions must be integer (r0, c0, r1, c1) boxes"
        raise ValueError(msg)
    return boxes.astype(np.int64)


def clip_box(
    box: tuple[int, int, int, int], shape: tuple[int, int]
) -> tuple[int, int, int, int]:
    r0, c0, r1, c1 = box
    return max(r0, 0), max(c0, 0), min(r1, shape[0]), min(c1, shape[1])
