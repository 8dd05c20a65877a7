"""The discernibility measure of a finished collage (issue 14, item 1).

*Can the source photo of each tile be found again from what the tile shows?*
The plan is rendered at :data:`RENDER_FACTOR` times the working size (3072 px
for a 1024 px collage) from the original photos (previews where an original is
gone), once without and once with the colour correction, and every tile of
each rendering is put to :func:`worker.engine.recognition.recognise_tiles`;
:func:`worker.engine.metrics.discernibility_shares` turns the verdicts into
shares of the collage's area and of its tiles, overall and per refinement level.

Too slow to hold back the collage (a few seconds: the rendering and SIFT on
7 Mpx twice), it runs after the collage is published: the CLI rewrites
``collage.json``, the worker adds it to the job's metrics.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np

from .library import PhotoLibrary
from .metrics import discernibility_shares
from .recognition import MIN_INLIERS, RATIO, FeatureIndex, TileRecognition, recognise_tiles
from .render import PhotoLoader, original_photos, render, upsample

__all__ = ["RENDER_FACTOR", "Measured", "measure_collage", "tile_verdicts"]

#: The rendering is this many times the working size (the print, seen up close).
RENDER_FACTOR = 3


@dataclass(frozen=True, slots=True)
class Measured:
    """``metrics``: the ``discernibility`` entry of a collage's metrics (see
    :func:`measure_collage`); ``corrected``/``uncorrected``: the per-tile verdicts;
    ``seconds``: time taken by step (``index``, ``render``, ``recognition`` of both
    renderings, ``total``)."""

    metrics: dict[str, Any]
    corrected: TileRecognition
    uncorrected: TileRecognition
    seconds: dict[str, float]


def _with_correction(uncorrected: np.ndarray, correction: np.ndarray) -> np.ndarray:
    """The print with the colour correction: the uncorrected print plus the correction
    resampled as :func:`~worker.engine.render.render_strips` does (within one level)."""
    layer = upsample(correction, max(uncorrected.shape[:2]))
    out = uncorrected.astype(np.float32) * np.float32(1.0 / 255.0) + layer
    return np.clip(out * 255.0 + 0.5, 0, 255).astype(np.uint8)


def measure_collage(
    plan: Mapping[str, Any],
    labels: np.ndarray,
    correction: np.ndarray,
    strength: np.ndarray,
    library: PhotoLibrary,
    *,
    factor: int = RENDER_FACTOR,
    load_photo: PhotoLoader | None = None,
    index: FeatureIndex | None = None,
) -> Measured:
    """Measure how much of a collage shows photos a person can recognise.

    Parameters
    ----------
    plan : mapping
        The collage's plan (``Finished.plan`` or ``collage.json``).
    labels, correction, strength : ndarray
        The working-resolution label map (H, W), colour correction (H, W, 3) and edge
        strength (H, W) of the collage (``Finished`` or the files beside the plan).
    library : PhotoLibrary
        The photo store the collage was made from, with SIFT features
        (:class:`~worker.engine.recognition.MissingFeaturesError` otherwise).
    factor : int
        The rendering's size over the working size.
    load_photo : callable, optional
        Photo loader of :func:`~worker.engine.render.render` (default: the originals).
    index : FeatureIndex, optional
        The library's feature index (default: built, or the cached one).

    Returns
    -------
    Measured
        ``metrics`` is ``{"corrected": shares, "uncorrected": shares, "render_side": px,
        "ratio": 0.75, "min_inliers": 8}`` with the shares of
        :func:`~worker.engine.metrics.discernibility_shares`.
    """
    if factor < 1:
        msg = f"factor must be >= 1, got {factor}"
        raise ValueError(msg)
    tiles: Sequence[Mapping[str, Any]] = plan["tiles"]
    if labels.shape != tuple(plan["size"]) or labels.max(initial=-1) >= len(tiles):
        msg = f"labels of shape {labels.shape} do not belong to this plan"
        raise ValueError(msg)
    clock = time.perf_counter()
    seconds: dict[str, float] = {}

    def lap(name: str) -> None:
        nonlocal clock
        now = time.perf_counter()
        seconds[name] = round(now - clock, 3)
        clock = now

    started = clock
    index = index or FeatureIndex.for_library(library)
    lap("index")
    side = factor * max(labels.shape)
    plain = render(plan, labels, np.zeros_like(correction, dtype=np.float32), strength,
                   load_photo or original_photos(library), size=side)
    lap("render")
    verdicts = _recognise_both(plain, correction, labels, tiles, library, index, factor)
    lap("recognition")
    seconds["total"] = round(time.perf_counter() - started, 3)
    levels = np.array([int(t["level"]) for t in tiles], np.int64)
    metrics = {
        "corrected": discernibility_shares(verdicts["corrected"].recognised, labels, levels),
        "uncorrected": discernibility_shares(verdicts["uncorrected"].recognised, labels,
                                             levels),
        "render_side": int(side),
        "ratio": RATIO,
        "min_inliers": MIN_INLIERS,
    }
    return Measured(metrics, verdicts["corrected"], verdicts["uncorrected"], seconds)


def _recognise_both(plain: np.ndarray, correction: np.ndarray, labels: np.ndarray,
                    tiles: Sequence[Mapping[str, Any]], library: PhotoLibrary,
                    index: FeatureIndex, factor: int) -> dict[str, TileRecognition]:
    """:func:`~worker.engine.recognition.recognise_tiles` on the uncorrected rendering
    and on it with the colour correction, side by side on two threads (OpenCV's SIFT
    releases the GIL)."""
    photo_ids = np.array([library.index_of(t["photo"]["sha256"]) for t in tiles], np.int64)
    shown = np.array([factor * max(t["size"]) for t in tiles], np.float64)
    images = {"uncorrected": plain, "corrected": _with_correction(plain, correction)}
    with ThreadPoolExecutor(max_workers=2) as pool:
        futures = {name: pool.submit(recognise_tiles, image, labels, photo_ids, index,
                                     shown_sides=shown)
                   for name, image in images.items()}
        return {name: future.result() for name, future in futures.items()}


def tile_verdicts(measured: Measured) -> list[dict[str, Any]]:
    """Per tile, for the plan: ``recognised`` and ``inliers`` with and without the
    colour correction (JSON-ready)."""
    c, u = measured.corrected, measured.uncorrected
    return [
        {"recognised": bool(c.recognised[k]), "inliers": int(c.inliers[k]),
         "recognised_uncorrected": bool(u.recognised[k]), "inliers_uncorrected": int(u.inliers[k])}
        for k in range(c.recognised.size)
    ]
