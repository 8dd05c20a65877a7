"""Print files people can take to a printer, and the deep-zoom pyramid, written by libvips.

The print is rendered strip by strip (:func:`worker.engine.render.render_strips`) into
a raw RGB file in the work directory (``rows x columns x 3`` bytes, one strip in memory
at a time). libvips then reads that file (memory-mapped, in order) and writes, again a
few rows or tiles at a time:

- a JPEG (with its quality) or TIFF (LZW), or a PNG, with the DPI asked for in the file
  (JFIF density, TIFF resolution tags, PNG ``pHYs``);
- or the Deep Zoom (DZI) pyramid the viewer reads: ``zoom.dzi`` and
  ``zoom_files/<level>/<col>_<row>.jpg`` (254 px tiles, 1 px overlap, down to one
  pixel) in one uncompressed zip, stored like any other file.

So the whole print is never in memory: a 16000 px pyramid peaks well under 3 GiB
(``tests/integration/test_zoom_memory.py``). libvips comes from ``pyvips`` with its
own binary (``pyvips-binary``); it is used only here, never by the engine.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from worker.engine.render import PhotoLoader, print_shape, render_strips

#: The pyramid's name inside its zip: ``zoom.dzi`` and ``zoom_files/...``.
PYRAMID_NAME = "zoom"
#: Deep Zoom tiles: 254 px plus a 1 px overlap on each inner side (256 px at most).
TILE_SIZE = 254
TILE_OVERLAP = 1
#: JPEG quality of the pyramid's tiles.
TILE_QUALITY = 90
#: File suffix of each output format.
SUFFIXES = {"png": ".png", "jpeg": ".jpg", "tiff": ".tif", "dzi": ".zip"}
#: ``on_rows(done, total)`` after each strip; raising stops the render.
RowsDone = Callable[[int, int], None]


@dataclass(frozen=True, slots=True)
class Output:
    """What to write: ``format`` (png, jpeg, tiff or dzi), the ``dpi`` to state in the
    file (0: none) and the JPEG ``quality`` (1-100; ignored by the other formats)."""

    format: str
    dpi: int = 0
    quality: int = 90

    def __post_init__(self) -> None:
        if self.format not in SUFFIXES:
            msg = f"format must be one of {', '.join(SUFFIXES)}, got {self.format!r}"
            raise ValueError(msg)
        if self.dpi < 0 or not 1 <= self.quality <= 100:
            msg = f"dpi must be >= 0 and quality in 1..100, got {self.dpi} and {self.quality}"
            raise ValueError(msg)


def write_raw(path: Path, strips: Iterable[tuple[int, np.ndarray]], rows: int,
              on_rows: RowsDone | None = None) -> None:
    """Append the uint8 ``(r, W, 3)`` strips, top first, to the raw file at ``path``;
    ``on_rows(done, rows)`` after each."""
    with open(path, "wb") as out:
        for top, strip in strips:
            out.write(np.ascontiguousarray(strip, dtype=np.uint8).tobytes())
            if on_rows is not None:
                on_rows(top + strip.shape[0], rows)


def _vips_image(raw: Path, shape: tuple[int, int], dpi: int):
    """The raw file as a libvips sRGB image (memory-mapped), with ``dpi`` as its
    resolution (libvips keeps pixels per millimetre)."""
    import pyvips

    height, width = shape
    expected = height * width * 3
    if raw.stat().st_size != expected:
        msg = f"the raw render holds {raw.stat().st_size} bytes, not {expected}"
        raise ValueError(msg)
    image = pyvips.Image.rawload(str(raw), width, height, 3)
    per_mm = dpi / 25.4 if dpi else 72 / 25.4
    return image.copy(interpretation="srgb", xres=per_mm, yres=per_mm)


def save(raw: Path, shape: tuple[int, int], output: Output, folder: Path) -> Path:
    """Write the raw ``(rows, columns)`` render at ``raw`` into ``folder`` (a fresh
    directory of this render's own) as ``output`` says; the path of what was written
    (``print.jpg``, ``print.tif``, ``print.png`` or the pyramid's ``zoom.zip``)."""
    image = _vips_image(raw, shape, output.dpi)
    if output.format == "dzi":
        out = folder / f"{PYRAMID_NAME}.zip"  # libvips names the zip's members after it
        image.dzsave(str(out), tile_size=TILE_SIZE, overlap=TILE_OVERLAP, depth="onepixel",
                     suffix=f".jpg[Q={TILE_QUALITY},keep=none]", compression=0)
        return out
    out = folder / f"print{SUFFIXES[output.format]}"
    if output.format == "jpeg":
        image.jpegsave(str(out), Q=output.quality)  # keep: JFIF density
    elif output.format == "tiff":
        image.tiffsave(str(out), compression="lzw", resunit="inch", keep="none")
    else:
        image.pngsave(str(out), compression=6, keep="none")
    return out


def render_file(folder: Path, plan: Mapping[str, Any], labels: np.ndarray,
                correction: np.ndarray, strength: np.ndarray, load_photo: PhotoLoader, *,
                size: int, output: Output, on_rows: RowsDone | None = None) -> Path:
    """Render the print of ``plan`` at long side ``size`` (see
    :func:`worker.engine.render.render_strips`) into ``folder`` (a fresh directory of this
    render's own) as ``output``: the raw render, strip by strip, then the file or pyramid
    libvips writes from it (the raw file is removed); the path of what was written."""
    shape = print_shape(plan, size)
    raw = folder / "print.raw"
    strips = render_strips(plan, labels, correction, strength, load_photo, size=size)
    write_raw(raw, strips, shape[0], on_rows)
    try:
        return save(raw, shape, output, folder)
    finally:
        raw.unlink(missing_ok=True)
