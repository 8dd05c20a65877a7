"""A cheap first look at an uploaded image: is it one, and how big is it?

Only the header is read (Pillow opens lazily), so an upload is answered at
once; the full decode, which finds truncated or corrupt pixel data, happens in
the indexer, and a photo it cannot decode is marked rejected with the reason.
"""

from __future__ import annotations

import struct
import warnings
from dataclasses import dataclass
from functools import cache
from pathlib import Path

from PIL import Image, UnidentifiedImageError

from backend.services.errors import InvalidInput

#: Formats the indexer decodes (Pillow names; HEIF via pillow-heif).
FORMATS = frozenset({"JPEG", "MPO", "PNG", "WEBP", "TIFF", "BMP", "GIF", "HEIF", "AVIF"})

#: The media type and file extension a stored file of each accepted format is served with.
MEDIA_TYPES: dict[str, tuple[str, str]] = {
    "JPEG": ("image/jpeg", ".jpg"), "MPO": ("image/jpeg", ".jpg"),
    "PNG": ("image/png", ".png"), "WEBP": ("image/webp", ".webp"),
    "TIFF": ("image/tiff", ".tif"), "BMP": ("image/bmp", ".bmp"),
    "GIF": ("image/gif", ".gif"), "HEIF": ("image/heif", ".heic"),
    "AVIF": ("image/avif", ".avif"),
}


@dataclass(frozen=True, slots=True)
class ImageInfo:
    format: str
    width: int
    height: int


@cache
def _register_heif() -> None:
    try:
        import pillow_heif
    except ImportError:  # pragma: no cover - a dependency, but HEIC is optional
        return
    pillow_heif.register_heif_opener()


def _signature(path: str | Path) -> str | None:
    """The supported format whose signature the file starts with (Pillow's own test)."""
    with open(path, "rb") as handle:
        head = handle.read(16)
    for name in sorted(FORMATS & Image.OPEN.keys()):
        accept = Image.OPEN[name][1]
        try:
            if accept is not None and accept(head):
                return name
        except (struct.error, IndexError, ValueError):  # too short for this format's test
            continue
    return None


def sniff_format(path: str | Path) -> str | None:
    """The accepted format (a key of :data:`MEDIA_TYPES`) that the file's header parses
    as, or ``None`` for anything else: what a stored file *is*, whatever its name or the
    uploader's content type said. Only the header is read (about 0.1 ms)."""
    _register_heif()
    openers = sorted(FORMATS & Image.OPEN.keys())  # MPO comes from the JPEG opener
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            with Image.open(path, formats=openers) as image:
                kind = image.format
    except Image.DecompressionBombError:  # a big print render: its header parsed fine
        kind = _signature(path)
    except (OSError, SyntaxError, ValueError):  # UnidentifiedImageError is an OSError
        return None
    return kind if kind in MEDIA_TYPES else None


def inspect_image(path: str | Path, *, max_pixels: int) -> ImageInfo:
    """Format and size from the header; :class:`InvalidInput` with the reason otherwise."""
    _register_heif()
    if Path(path).stat().st_size == 0:
        raise InvalidInput("empty file", code="empty")
    try:
        with warnings.catch_warnings():
            # Pillow warns from ~89 MP on: max_pixels, checked below, is the limit that counts
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            with Image.open(path) as image:
                info = ImageInfo(image.format or "", *image.size)
    except UnidentifiedImageError:
        kind = _signature(path)
        if kind is not None:  # it starts like one, but its header is damaged (or 0 wide)
            raise InvalidInput(f"corrupt {kind} header: unreadable", code="corrupt") from None
        msg = "not an image Photocollage can read (JPEG, PNG, WebP, TIFF, BMP, GIF or HEIC)"
        raise InvalidInput(msg, code="not_an_image") from None
    except Image.DecompressionBombError:  # over twice Pillow's limit: never opened at all
        limit = min(max_pixels, 2 * (Image.MAX_IMAGE_PIXELS or max_pixels))
        msg = f"too many pixels (limit {limit:,}): possibly a decompression bomb"
        raise InvalidInput(msg, code="too_many_pixels") from None
    except (OSError, SyntaxError, ValueError) as exc:
        msg = f"corrupt image header: {exc}"
        raise InvalidInput(msg, code="corrupt") from None
    if info.format not in FORMATS:
        msg = f"unsupported image format {info.format or 'unknown'}"
        raise InvalidInput(msg, code="unsupported_format")
    if info.width < 1 or info.height < 1:
        raise InvalidInput("the image has no pixels", code="empty")
    if info.width * info.height > max_pixels:
        msg = (f"{info.width}x{info.height} is {info.width * info.height:,} pixels, over the "
               f"limit of {max_pixels:,}")
        raise InvalidInput(msg, code="too_many_pixels")
    return info
