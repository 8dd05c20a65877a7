"""Print-size rendering of a saved plan (ALGORITHM.md section 8; issue "print size").

Matching works on the index at low resolution, so a collage can be rendered at
any size from its plan without matching again: every tile's ORIGINAL photo is
placed at the plan's size and translation scaled by ``factor``, blended with
the feathering weights of the working-resolution label map (resampled), and
the colour correction (``result - uncorrected`` at working resolution, a
smooth layer plus small detail) is resampled and added.

Memory stays bounded: the output is built in horizontal strips; only the
photos of tiles that reach into the current strip are held (as uint8).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Mapping, Sequence
from typing import Any

import cv2
import numpy as np

from .compositing import feather_weights

__all__ = ["library_loader", "render_strips", "render", "upsample"]

PhotoLoader = Callable[[Mapping[str, Any], tuple[int, int]], np.ndarray]


def library_loader(library, fallbacks: list[str] | None = None) -> PhotoLoader:
    """A :data:`PhotoLoader` of a ``store.Library``: each tile's original photo, decoded
    just large enough, or its preview when the original is gone or unreadable (its name
    is then appended to ``fallbacks``)."""
    from .io import ImageDecodeError, read_image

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


def _remap(image: np.ndarray, rows: np.ndarray, cols: np.ndarray, factor: float,
           origin: tuple[int, int]) -> np.ndarray:
    """Bilinear samples of ``image`` (whose pixel (0, 0) is working pixel ``origin``)
    at the centres of print pixels ``rows`` x ``cols``."""
    map_y = ((rows + 0.5) / factor - 0.5 - origin[0]).astype(np.float32)
    map_x = ((cols + 0.5) / factor - 0.5 - origin[1]).astype(np.float32)
    grid_x, grid_y = np.meshgrid(map_x, map_y)
    return cv2.remap(np.ascontiguousarray(image, dtype=np.float32), grid_x, grid_y,
                     interpolation=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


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
    print_boxes = []
    for tile in tiles:
        r, c = tile["translation"]
        h, w = tile["size"]
        print_boxes.append((round(r * factor), round(c * factor),
                            round(h * factor), round(w * factor)))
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
            photo = cache.get(k)
            if photo is None:
                source = load_photo(tiles[k], (ph, pw))
                interp = cv2.INTER_AREA if source.shape[0] > ph else cv2.INTER_CUBIC
                photo = np.clip(cv2.resize(source, (pw, ph), interpolation=interp) * 255.0 + 0.5,
                                0, 255).astype(np.uint8)
                cache[k] = photo
            # the part of [p0, p1) x [q0, q1) the photo covers
            y0, y1 = max(p0, oy), min(p1, oy + ph)
            x0, x1 = max(q0, ox), min(q1, ox + pw)
            if y0 >= y1 or x0 >= x1:
                continue
            w_k = _remap(weight, rows[y0 - top:y1 - top], cols[x0:x1], factor, (b0, c0))
            w_k = np.clip(w_k, 0.0, None)
            pixels = photo[y0 - oy:y1 - oy, x0 - ox:x1 - ox].astype(np.float32) / 255.0
            accum[y0 - top:y1 - top, x0:x1] += pixels * w_k[..., None]
            total[y0 - top:y1 - top, x0:x1] += w_k
        strip = accum / np.maximum(total, 1e-6)[..., None]
        strip += _remap(correction, rows, cols, factor, (0, 0))
        yield top, np.clip(strip * 255.0 + 0.5, 0, 255).astype(np.uint8)


def render(plan: Mapping[str, Any], labels: np.ndarray, correction: np.ndarray,
           strength: np.ndarray, load_photo: PhotoLoader, *, size: int,
           strip_rows: int = 256) -> np.ndarray:
    """The whole print as one uint8 (H', W', 3) array (see :func:`render_strips`)."""
    height, width = (int(v) for v in plan["size"])
    factor = size / max(height, width)
    out = np.zeros((round(height * factor), round(width * factor), 3), np.uint8)
    for top, strip in render_strips(plan, labels, correction, strength, load_photo, size=size,
                                    strip_rows=strip_rows):
        out[top:top + strip.shape[0]] = strip
    return out
