"""Print-size rendering of a saved plan (ALGORITHM.md section 8; issue "print size").

Matching works on the index at low resolution, so a collage can be rendered at
any size from its plan without matching again: every tile's ORIGINAL photo is
placed at the plan's size and translation scaled by ``factor``, blended with
the feathering weights of the working-resolution label map (resampled), and
the colour correction (``result - uncorrected`` at working resolution, a
smooth layer plus small detail) is resampled and added.

Memory stays bounded: the output is built in horizontal strips; only the
photos of tiles that reach into the current strip are held (as uint8), and
:func:`render_png` streams the strips to the PNG encoder, so a print of any size
is never whole in memory (a 16000 px print peaks well under 3 GiB).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Mapping, Sequence
from typing import Any, BinaryIO

import cv2
import numpy as np

from .compositing import feather_weights
from .io import ImageDecodeError, read_image, write_png_strips
from .library import PhotoSource

__all__ = ["original_photos", "print_shape", "render", "render_png", "render_strips",
           "upsample"]

PhotoLoader = Callable[[Mapping[str, Any], tuple[int, int]], np.ndarray]
#: ``on_rows(done, total)`` after each strip; raising stops the render.
RowsDone = Callable[[int, int], None]


def original_photos(library: PhotoSource, *, fallbacks: list[str] | None = None
                    ) -> PhotoLoader:
    """A :data:`PhotoLoader` of the tiles' originals, decoded no larger than needed
    (JPEG DCT scaling), or their previews where an original is gone or unreadable (its
    name appended to ``fallbacks``)."""

    def load_photo(tile: Mapping[str, Any], shape: tuple[int, int]) -> np.ndarray:
        index = library.index_of(tile["photo"]["sha256"])
        source = library.source_path(index)
        if source is not None:
            try:
                return read_image(source, min_long_side=max(shape))
            except (ImageDecodeError, OSError):
                pass
        if fallbacks is not None:
            fallbacks.append(tile["photo"]["name"])
        return library.preview(index)

    return load_photo


def print_shape(plan: Mapping[str, Any], size: int) -> tuple[int, int]:
    """``(rows, columns)`` of the print of ``plan`` whose long side is ``size``."""
    height, width = (int(v) for v in plan["size"])
    factor = size / max(height, width)
    return round(height * factor), round(width * factor)


def _remap(image: np.ndarray, rows: np.ndarray, cols: np.ndarray, factor: float,
           origin: tuple[int, int]) -> np.ndarray:
    """Bilinear samples of ``image`` (whose pixel (0, 0) is working pixel ``origin``)
    at the centres of print pixels ``rows`` x ``cols``."""
    map_y = ((rows + 0.5) / factor - 0.5 - origin[0]).astype(np.float32)
    map_x = ((cols + 0.5) / factor - 0.5 - origin[1]).astype(np.float32)
    grid_x, grid_y = np.meshgrid(map_x, map_y)
    return cv2.remap(np.ascontiguousarray(image, dtype=np.float32), grid_x, grid_y,
                     interpolation=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


def _print_photo(source: np.ndarray, shape: tuple[int, int],
                 window: tuple[int, int, int, int]) -> np.ndarray:
    """The ``window`` (r0, c0, r1, c1) of a tile's photo resized to its print size
    ``(h, w)``, as uint8: converted to 8 bits first (no float copy of a large original);
    an enlarged photo is resampled only where the print shows it (a tile reaching far
    beyond the canvas costs the part on it, not its whole extent)."""
    pixels = cv2.convertScaleAbs(np.ascontiguousarray(source), alpha=255.0)  # [0, 1] -> 0..255
    del source
    (ph, pw), (r0, c0, r1, c1) = shape, window
    if pixels.shape[0] > ph:  # shrunk: no larger than the decoded original
        return cv2.resize(pixels, (pw, ph), interpolation=cv2.INTER_AREA)[r0:r1, c0:c1].copy()
    # cv2.resize's pixel-centre mapping, src = (dst + 0.5) * scale - 0.5, from the window on
    sy, sx = pixels.shape[0] / ph, pixels.shape[1] / pw
    matrix = np.array([[sx, 0.0, (c0 + 0.5) * sx - 0.5], [0.0, sy, (r0 + 0.5) * sy - 0.5]])
    return cv2.warpAffine(pixels, matrix, (c1 - c0, r1 - r0),
                          flags=cv2.INTER_CUBIC | cv2.WARP_INVERSE_MAP,
                          borderMode=cv2.BORDER_REPLICATE)


def _windows(boxes: Sequence[tuple[int, int, int, int]], weights: Sequence[Any],
             factor: float, out_shape: tuple[int, int]) -> list[tuple[int, int, int, int]]:
    """Per tile, the part of its photo the print shows, in photo pixels (r0, c0, r1, c1):
    its box clipped to its weights' bounding box and to the canvas (may be empty)."""
    windows = []
    for (oy, ox, ph, pw), ((b0, c0, b1, c1), _weight) in zip(boxes, weights, strict=True):
        y0 = max(oy, math.floor(b0 * factor), 0)
        y1 = min(oy + ph, math.ceil(b1 * factor), out_shape[0])
        x0 = max(ox, math.floor(c0 * factor), 0)
        x1 = min(ox + pw, math.ceil(c1 * factor), out_shape[1])
        windows.append((y0 - oy, x0 - ox, max(y1, y0) - oy, max(x1, x0) - ox))
    return windows


def _accumulate(sums: tuple[np.ndarray, np.ndarray, int], photo: np.ndarray,
                photo_origin: tuple[int, int], weight: np.ndarray,
                weight_origin: tuple[int, int], span: tuple[int, int, int, int],
                factor: float) -> None:
    """Add a tile's photo times its (resampled) weight to a strip's sums, over the print
    pixels ``span`` = (y0, y1, x0, x1). ``sums`` = (weighted colour, weight, the strip's
    first row); the photo's and the weight's (0, 0) are at the given print / working
    pixels."""
    accum, total, top = sums
    y0, y1, x0, x1 = span
    w_k = np.clip(_remap(weight, np.arange(y0, y1), np.arange(x0, x1), factor, weight_origin),
                  0.0, None)
    py, px = photo_origin
    pixels = photo[y0 - py:y1 - py, x0 - px:x1 - px].astype(np.float32) / 255.0
    accum[y0 - top:y1 - top, x0:x1] += pixels * w_k[..., None]
    total[y0 - top:y1 - top, x0:x1] += w_k


def upsample(layer: np.ndarray, size: int) -> np.ndarray:
    """A working-resolution ``(H, W[, C])`` float layer resampled bilinearly to the print
    of long side ``size``, exactly as :func:`render_strips` resamples the correction."""
    height, width = layer.shape[:2]
    factor = size / max(height, width)
    rows = np.arange(round(height * factor))
    cols = np.arange(round(width * factor))
    return _remap(layer, rows, cols, factor, (0, 0))


def render_strips(
    plan: Mapping[str, Any],
    labels: np.ndarray,
    correction: np.ndarray,
    strength: np.ndarray,
    load_photo: PhotoLoader,
    *,
    size: int,
    strip_rows: int = 256,
) -> Iterator[tuple[int, np.ndarray]]:
    """Yield ``(row, strip)`` pairs: uint8 (rows, W, 3) strips of the print, top first.

    Parameters
    ----------
    plan : mapping
        ``collage.json``: ``size`` (H, W) and ``tiles`` with ``size``,
        ``translation`` and ``photo``; ``params.feather``.
    labels : (H, W) int
        Which tile owns each working pixel (index into ``plan["tiles"]``).
    correction : (H, W, 3) float
        ``result - uncorrected`` at working resolution.
    strength : (H, W) float in [0, 1]
        Edge strength steering the feathering (crisp seams along edges).
    load_photo : callable
        ``load_photo(tile, (h, w))`` returns the tile's photo as float32 RGB at
        least ``(h, w)`` large (the original, or a preview if it is gone).
    size : int
        Long side of the print in pixels.
    """
    height, width = (int(v) for v in plan["size"])
    if labels.shape != (height, width) or correction.shape != (height, width, 3):
        msg = (f"labels {labels.shape} and correction {correction.shape} do not match the "
               f"plan's size {(height, width)}")
        raise ValueError(msg)
    if size < 1:
        msg = f"size must be >= 1, got {size}"
        raise ValueError(msg)
    tiles: Sequence[Mapping[str, Any]] = plan["tiles"]
    factor = size / max(height, width)
    out_h, out_w = round(height * factor), round(width * factor)
    feather = float(plan.get("params", {}).get("feather", 8.0))
    weights = feather_weights(labels, strength, radii=(1.0, max(1.0, feather / 3), feather),
                              n_labels=len(tiles))
    print_boxes = [(round(tile["translation"][0] * factor), round(tile["translation"][1] * factor),
                    round(tile["size"][0] * factor), round(tile["size"][1] * factor))
                   for tile in tiles]
    windows = _windows(print_boxes, weights, factor, (out_h, out_w))
    cache: dict[int, np.ndarray] = {}
    for top in range(0, out_h, strip_rows):
        bottom = min(out_h, top + strip_rows)
        rows = np.arange(top, bottom)
        cols = np.arange(out_w)
        accum = np.zeros((bottom - top, out_w, 3), np.float32)
        total = np.zeros((bottom - top, out_w), np.float32)
        for k, (bbox, weight) in enumerate(weights):
            b0, c0, b1, c1 = bbox
            p0, p1 = max(top, math.floor(b0 * factor)), min(bottom, math.ceil(b1 * factor))
            q0, q1 = max(0, math.floor(c0 * factor)), min(out_w, math.ceil(c1 * factor))
            if p0 >= p1 or q0 >= q1:
                if math.ceil(b1 * factor) <= top:
                    cache.pop(k, None)
                continue
            oy, ox, ph, pw = print_boxes[k]
            r0, c0w, r1, c1w = windows[k]
            # the part of [p0, p1) x [q0, q1) the photo covers
            y0, y1 = max(p0, oy + r0), min(p1, oy + r1)
            x0, x1 = max(q0, ox + c0w), min(q1, ox + c1w)
            if y0 >= y1 or x0 >= x1:
                continue
            photo = cache.get(k)
            if photo is None:
                photo = cache[k] = _print_photo(load_photo(tiles[k], (ph, pw)), (ph, pw),
                                                windows[k])
            # the cached window's (0, 0) is print pixel (oy + r0, ox + c0w)
            _accumulate((accum, total, top), photo, (oy + r0, ox + c0w), weight, (b0, c0),
                        (y0, y1, x0, x1), factor)
        strip = accum / np.maximum(total, 1e-6)[..., None]
        strip += _remap(correction, rows, cols, factor, (0, 0))
        yield top, np.clip(strip * 255.0 + 0.5, 0, 255).astype(np.uint8)


def render(plan: Mapping[str, Any], labels: np.ndarray, correction: np.ndarray,
           strength: np.ndarray, load_photo: PhotoLoader, *, size: int,
           strip_rows: int = 256) -> np.ndarray:
    """The whole print as one uint8 (H', W', 3) array, assembled from
    :func:`render_strips` (for sizes that fit in memory, e.g. the 3x rendering the
    discernibility measure reads; prints go to :func:`render_png`)."""
    out = np.zeros((*print_shape(plan, size), 3), np.uint8)
    for top, strip in render_strips(plan, labels, correction, strength, load_photo, size=size,
                                    strip_rows=strip_rows):
        out[top:top + strip.shape[0]] = strip
    return out


def render_png(out: BinaryIO, plan: Mapping[str, Any], labels: np.ndarray,
               correction: np.ndarray, strength: np.ndarray, load_photo: PhotoLoader, *,
               size: int, on_rows: RowsDone | None = None, compress_level: int = 6,
               strip_rows: int = 256) -> tuple[int, int]:
    """Render the print (see :func:`render_strips`) as a PNG written to ``out`` strip by
    strip; its ``(rows, columns)``. ``on_rows(done, total)`` is called after each strip
    (an exception it raises stops the render)."""
    height, width = print_shape(plan, size)

    def strips() -> Iterator[np.ndarray]:
        for top, strip in render_strips(plan, labels, correction, strength, load_photo,
                                        size=size, strip_rows=strip_rows):
            yield strip
            if on_rows is not None:
                on_rows(top + strip.shape[0], height)

    write_png_strips(out, height, width, strips(), compress_level=compress_level)
    return height, width
