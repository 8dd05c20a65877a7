"""The engine's file I/O: decoding photos to float RGB and writing files atomically.

Decoding (:func:`read_image`) turns anything a photo library may hold into an
upright ``(M, N, 3)`` float32 sRGB image in [0, 1] (ALGORITHM.md section 0
works from there): EXIF orientation applied, embedded ICC profiles converted
to sRGB, transparency composited over white, 16-bit greys kept at full
precision, the first frame of animations. Every failure is an
:class:`ImageDecodeError` carrying a reason a person can act on, raised
before any large allocation (the pixel limit is checked on the header).

Writing (:func:`atomic_write_bytes`, :func:`atomic_open`, :func:`write_png`)
always goes through a temporary file in the destination's directory that is
flushed, fsync'ed and renamed over the target, so a reader never sees a
half-written file, whatever happens to the writer.
"""

from __future__ import annotations

import contextlib
import functools
import io
import os
import re
import struct
import tempfile
import warnings
import zlib
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import IO, BinaryIO, NamedTuple

import cv2
import numpy as np
from PIL import Image, ImageCms, ImageOps, UnidentifiedImageError

__all__ = [
    "IMAGE_SUFFIXES",
    "DecodedImage",
    "ImageDecodeError",
    "atomic_open",
    "atomic_write_bytes",
    "decode_image",
    "encode_jpeg",
    "fsync_directory",
    "is_image_name",
    "read_image",
    "to_uint8",
    "write_png",
    "write_png_strips",
]

#: File name suffixes (lower case, with the dot) that are taken for photos.
IMAGE_SUFFIXES: frozenset[str] = frozenset(
    {".jpg", ".jpeg", ".png", ".webp", ".tif", ".tiff", ".bmp", ".gif", ".heic", ".heif"}
)

DEFAULT_MAX_PIXELS = 100_000_000

# Exceptions Pillow's decoders raise on damaged data (RuntimeError: pillow-heif passes
# libheif's errors on so, e.g. a size in the file that libheif refuses to allocate).
_DECODE_ERRORS = (OSError, SyntaxError, ValueError, EOFError, IndexError, TypeError, struct.error,
                  RuntimeError)
_BOMB_PIXELS = re.compile(r"\((\d+) pixels\)")
_WHITE = np.float32(1.0)


class ImageDecodeError(ValueError):
    """A file that cannot be used as a photo; ``str(error)`` is the human reason."""


class DecodedImage(NamedTuple):
    """A decoded photo and the upright size of the original it came from.

    ``pixels`` may be smaller than ``(height, width)`` when draft decoding was
    allowed to shrink a JPEG (see ``min_long_side`` of :func:`decode_image`).
    """

    pixels: np.ndarray
    height: int
    width: int


def is_image_name(name: str | os.PathLike[str]) -> bool:
    """True if the file name has one of :data:`IMAGE_SUFFIXES` (case-insensitive)."""
    return Path(name).suffix.lower() in IMAGE_SUFFIXES


@functools.cache
def _register_heif() -> None:
    """Teach Pillow HEIC/HEIF, once per process, on first use."""
    try:
        import pillow_heif
    except ImportError:  # pragma: no cover - pillow-heif is a dependency
        return
    pillow_heif.register_heif_opener()


def _megapixels(pixels: int) -> str:
    return f"{pixels / 1e6:.1f} MP"


def _limit_message(width: int, height: int, max_pixels: int) -> str:
    pixels = width * height
    return (
        f"{width}x{height} = {_megapixels(pixels)} exceeds the limit of "
        f"{_megapixels(max_pixels)}"
    )


_MAGIC = (
    (b"\xff\xd8\xff", "JPEG"),
    (b"\x89PNG\r\n\x1a\n", "PNG"),
    (b"GIF8", "GIF"),
    (b"BM", "BMP"),
    (b"II*\x00", "TIFF"),
    (b"MM\x00*", "TIFF"),
)


def _sniff_format(fp: IO[bytes] | Path) -> str:
    """Name the format from the magic bytes, for error messages only."""
    try:
        if isinstance(fp, Path):
            with fp.open("rb") as handle:
                head = handle.read(16)
        else:
            fp.seek(0)
            head = fp.read(16)
    except OSError:
        return "image"
    if head[:4] == b"RIFF" and head[8:12] == b"WEBP":
        return "WebP"
    if head[4:8] == b"ftyp":
        return "HEIF"
    return next((name for magic, name in _MAGIC if head.startswith(magic)), "image")


def _open(source: Path | bytes, max_pixels: int) -> Image.Image:
    """Open lazily (header only) and check the declared size against ``max_pixels``."""
    if isinstance(source, bytes | bytearray | memoryview):
        if len(source) == 0:
            msg = "empty file"
            raise ImageDecodeError(msg)
        fp: IO[bytes] | Path = io.BytesIO(source)
    else:
        fp = Path(source)
        try:
            if fp.stat().st_size == 0:
                msg = "empty file"
                raise ImageDecodeError(msg)
        except OSError as exc:
            msg = f"cannot read file: {exc.strerror or exc}"
            raise ImageDecodeError(msg) from exc
    _register_heif()
    with warnings.catch_warnings():
        # Pillow's own bomb warning is replaced by the max_pixels check below.
        warnings.simplefilter("ignore", Image.DecompressionBombWarning)
        try:
            image = Image.open(fp)
        except Image.DecompressionBombError as exc:
            found = _BOMB_PIXELS.search(str(exc))
            pixels = int(found.group(1)) if found else 0
            if pixels > max_pixels:
                msg = f"{_megapixels(pixels)} exceeds the limit of {_megapixels(max_pixels)}"
            else:
                msg = f"{_megapixels(pixels)} exceeds Pillow's decompression-bomb limit"
            raise ImageDecodeError(msg) from exc
        except UnidentifiedImageError as exc:
            kind = _sniff_format(fp)
            if kind == "image":
                msg = "not an image (unrecognised format)"
            else:  # the signature of a known format, but a header Pillow cannot parse
                msg = f"truncated or corrupt {kind}: unreadable header"
            raise ImageDecodeError(msg) from exc
        except (FileNotFoundError, IsADirectoryError, PermissionError) as exc:
            msg = f"cannot read file: {exc.strerror or exc}"
            raise ImageDecodeError(msg) from exc
        except _DECODE_ERRORS as exc:
            msg = f"truncated or corrupt {_sniff_format(fp)}: {exc}"
            raise ImageDecodeError(msg) from exc
    width, height = image.size
    if width <= 0 or height <= 0:
        image.close()
        msg = f"zero-size image ({width}x{height})"
        raise ImageDecodeError(msg)
    if width * height > max_pixels:
        image.close()
        raise ImageDecodeError(_limit_message(width, height, max_pixels))
    return image


def _draft(image: Image.Image, min_long_side: int | None) -> None:
    """Let a JPEG decode at 1/2, 1/4 or 1/8 scale while its long side stays >= the minimum."""
    if min_long_side is None or image.format not in ("JPEG", "MPO"):
        return
    width, height = image.size
    long_side = max(width, height)
    # The largest DCT scale whose result, ceil(side / scale), keeps the long side large enough.
    scale = next((s for s in (8, 4, 2) if -(-long_side // s) >= min_long_side), 1)
    if scale == 1:
        return
    # draft() picks the largest scale with size // requested >= scale on both sides.
    image.draft("RGB", (max(1, width // scale), max(1, height // scale)))


# Descriptions of the standard sRGB profile as cameras and editors embed it.
_SRGB_NAMES = frozenset({"sRGB", "sRGB built-in", "sRGB IEC61966-2.1", "sRGB IEC61966-2-1"})


@functools.lru_cache(maxsize=32)
def _icc_transform(
    profile: bytes, in_mode: str, out_mode: str
) -> ImageCms.ImageCmsTransform | None:
    """A cached transform from an embedded profile to sRGB; None if sRGB already or broken."""
    try:
        source = ImageCms.ImageCmsProfile(io.BytesIO(profile))
        description = ImageCms.getProfileDescription(source).strip()
        if in_mode in ("RGB", "RGBA") and (
            description in _SRGB_NAMES or description.startswith("sRGB IEC61966-2")
        ):
            return None  # already sRGB: skip a transform that would change nothing
        return ImageCms.buildTransform(
            source, ImageCms.createProfile("sRGB"), in_mode, out_mode
        )
    except (ImageCms.PyCMSError, OSError, ValueError, TypeError):
        return None


def _apply_icc(image: Image.Image) -> Image.Image:
    profile = image.info.get("icc_profile")
    if not profile or image.mode not in ("RGB", "RGBA", "CMYK", "L"):
        return image
    out_mode = "RGBA" if image.mode == "RGBA" else "RGB"
    transform = _icc_transform(bytes(profile), image.mode, out_mode)
    if transform is None:
        return image
    try:
        return transform.apply(image)
    except (ImageCms.PyCMSError, OSError, ValueError):
        return image


def _grey_to_rgb(grey: np.ndarray) -> np.ndarray:
    # float images (TIFF mode F) may hold NaN or infinities: NaN reads as black
    grey = np.nan_to_num(grey, nan=0.0, posinf=1.0, neginf=0.0)
    return np.repeat(np.clip(grey, 0.0, 1.0)[:, :, None].astype(np.float32), 3, axis=2)


def _to_rgb(image: Image.Image, *, as_uint8: bool) -> np.ndarray:
    """Any Pillow mode -> (M, N, 3) sRGB, alpha composited over white.

    float32 in [0, 1], or uint8 when ``as_uint8`` (8-bit RGB then needs no
    conversion at all: the fast path of indexing).
    """
    mode = image.mode
    if mode.startswith("I;16") or mode == "I":
        rgb = _grey_to_rgb(np.asarray(image).astype(np.float32) / np.float32(65535.0))
        return to_uint8(rgb) if as_uint8 else rgb
    if mode == "F":
        rgb = _grey_to_rgb(np.asarray(image, dtype=np.float32))
        return to_uint8(rgb) if as_uint8 else rgb
    if mode == "P":
        image = image.convert("RGBA" if "transparency" in image.info else "RGB")
    elif mode in ("PA", "RGBa", "La"):
        image = image.convert("RGBA")
    elif mode == "1":
        image = image.convert("L")
    elif mode not in ("RGB", "RGBA", "L", "LA", "CMYK"):
        image = image.convert("RGB")
    image = _apply_icc(image)
    if image.mode == "CMYK":
        image = image.convert("RGB")
    pixels = np.asarray(image)
    if image.mode == "L":
        pixels = np.repeat(pixels[:, :, None], 3, axis=2)
    elif image.mode == "LA":
        pixels = np.repeat(pixels, (3, 1), axis=2)
    if pixels.shape[2] == 3:
        if as_uint8:
            return np.ascontiguousarray(pixels)
        return pixels.astype(np.float32) * np.float32(1.0 / 255.0)
    scale = np.float32(1.0 / 255.0)
    alpha = pixels[:, :, 3:4].astype(np.float32) * scale
    rgb = pixels[:, :, :3].astype(np.float32) * scale * alpha + (_WHITE - alpha)
    return to_uint8(rgb) if as_uint8 else np.ascontiguousarray(rgb, dtype=np.float32)


def decode_image(
    source: Path | str | bytes,
    *,
    max_pixels: int = DEFAULT_MAX_PIXELS,
    min_long_side: int | None = None,
    as_uint8: bool = False,
) -> DecodedImage:
    """Decode a photo; like :func:`read_image` but also returns the original upright size.

    With ``as_uint8`` the pixels are ``(M, N, 3)`` uint8 sRGB instead of float
    (16-bit sources are rounded to 8 bits): cheaper when the result is
    resized and re-encoded anyway.
    """
    if max_pixels < 1:
        msg = f"max_pixels must be >= 1, got {max_pixels}"
        raise ValueError(msg)
    if min_long_side is not None and min_long_side < 1:
        msg = f"min_long_side must be >= 1, got {min_long_side}"
        raise ValueError(msg)
    if isinstance(source, str):
        source = Path(source)
    image = _open(source, max_pixels)
    with image:
        width, height = image.size
        kind = image.format or "image"
        try:
            image.seek(0)
            _draft(image, min_long_side)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                image.load()
        except Image.DecompressionBombError as exc:
            raise ImageDecodeError(_limit_message(width, height, max_pixels)) from exc
        except _DECODE_ERRORS as exc:
            msg = f"truncated or corrupt {kind}: {exc}"
            raise ImageDecodeError(msg) from exc
        orientation = 1
        try:
            orientation = int(image.getexif().get(0x0112, 1))
            ImageOps.exif_transpose(image, in_place=True)
        except Exception:  # broken EXIF must not lose the photo
            orientation = 1
        if orientation in (5, 6, 7, 8):
            width, height = height, width
        try:
            pixels = _to_rgb(image, as_uint8=as_uint8)
        except _DECODE_ERRORS as exc:
            msg = f"unsupported {kind} pixel format {image.mode!r}: {exc}"
            raise ImageDecodeError(msg) from exc
    if pixels.size == 0:
        msg = f"zero-size image ({width}x{height})"
        raise ImageDecodeError(msg)
    return DecodedImage(pixels, height, width)


def read_image(
    source: Path | str | bytes,
    *,
    max_pixels: int = DEFAULT_MAX_PIXELS,
    min_long_side: int | None = None,
) -> np.ndarray:
    """Decode a photo file (or its bytes) to an upright float32 RGB image.

    Parameters
    ----------
    source : Path or bytes
        The file, or its whole content.
    max_pixels : int
        Largest accepted ``width * height``, checked on the header before decoding.
    min_long_side : int, optional
        Allow JPEG DCT-domain downscaling (1/2, 1/4, 1/8) as long as the long side
        of the result stays >= this; other formats always decode at full size.

    Returns
    -------
    (M, N, 3) float32 ndarray
        sRGB in [0, 1], EXIF orientation applied.

    Raises
    ------
    ImageDecodeError
        Empty, truncated, corrupt, not an image, zero-size or over ``max_pixels``.
    """
    return decode_image(source, max_pixels=max_pixels, min_long_side=min_long_side).pixels


def to_uint8(image: np.ndarray) -> np.ndarray:
    """Float [0, 1] -> uint8 0..255 (rounded, clipped); uint8 passes through."""
    if image.dtype == np.uint8:
        return image
    if not np.issubdtype(image.dtype, np.floating):
        msg = f"expected a float image in [0, 1] or uint8, got dtype {image.dtype}"
        raise ValueError(msg)
    scaled = np.clip(np.asarray(image, dtype=np.float32) * np.float32(255.0) + 0.5, 0.0, 255.0)
    return scaled.astype(np.uint8)


def encode_jpeg(image: np.ndarray, quality: int = 90) -> bytes:
    """Encode an ``(M, N, 3)`` RGB or ``(M, N)`` grey image (float [0, 1] or uint8) as JPEG."""
    if not 1 <= quality <= 100:
        msg = f"quality must be in [1, 100], got {quality}"
        raise ValueError(msg)
    if image.ndim not in (2, 3) or (image.ndim == 3 and image.shape[2] != 3) or image.size == 0:
        msg = f"expected an (M, N, 3) or (M, N) image, got shape {image.shape}"
        raise ValueError(msg)
    buffer = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(to_uint8(image))).save(
        buffer, format="JPEG", quality=int(quality)
    )
    return buffer.getvalue()


def fsync_directory(directory: Path) -> None:
    """Make the names created or renamed in ``directory`` durable (best effort)."""
    with contextlib.suppress(OSError):
        fd = os.open(directory, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


@contextlib.contextmanager
def atomic_open(
    path: str | os.PathLike[str],
    mode: str = "wb",
    *,
    durable: bool = True,
    sync_dir: bool | None = None,
) -> Iterator[IO[bytes]]:
    """Open ``path`` for writing so that it appears complete or not at all.

    Writes go to a hidden temporary file in the same directory; on a clean exit
    it is flushed, fsync'ed (``durable``) and renamed over ``path``, then the
    directory is fsync'ed (``sync_dir``, default ``durable``; skip it when a
    later durable write in the same file system commits the rename anyway).
    On an exception the temporary file is removed and ``path`` is left as it was.
    """
    if mode not in ("wb", "w"):
        msg = f"atomic_open supports modes 'wb' and 'w', got {mode!r}"
        raise ValueError(msg)
    target = Path(path)
    fd, temp_name = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp")
    temp = Path(temp_name)
    try:
        os.fchmod(fd, 0o644)
        with os.fdopen(fd, mode) as handle:
            yield handle
            handle.flush()
            if durable:
                os.fsync(handle.fileno())
        os.replace(temp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            temp.unlink()
        raise
    if durable if sync_dir is None else sync_dir:
        fsync_directory(target.parent)


def atomic_write_bytes(
    path: str | os.PathLike[str],
    data: bytes,
    *,
    durable: bool = True,
    sync_dir: bool | None = None,
) -> None:
    """Write ``data`` to ``path`` atomically (temporary file, fsync, rename; see
    :func:`atomic_open`)."""
    with atomic_open(path, "wb", durable=durable, sync_dir=sync_dir) as handle:
        handle.write(data)


def encode_png(image: np.ndarray) -> bytes:
    """PNG bytes of an image.

    Accepts float ``(M, N, 3)`` RGB or ``(M, N)`` grey in [0, 1] (stored as
    8 bits), ``uint8`` or ``uint16`` grey/RGB (stored as is: 16-bit label
    images keep their values) and ``bool`` masks (0 / 255).
    """
    if image.ndim not in (2, 3) or (image.ndim == 3 and image.shape[2] != 3) or image.size == 0:
        msg = f"expected an (M, N, 3) or (M, N) image, got shape {image.shape}"
        raise ValueError(msg)
    if image.dtype == np.bool_:
        pixels = image.astype(np.uint8) * np.uint8(255)
    elif image.dtype in (np.uint8, np.uint16):
        pixels = image
    elif np.issubdtype(image.dtype, np.floating):
        pixels = to_uint8(image)
    else:
        msg = f"PNG images are float, bool, uint8 or uint16, got dtype {image.dtype}"
        raise ValueError(msg)
    if pixels.ndim == 3:
        pixels = cv2.cvtColor(np.ascontiguousarray(pixels), cv2.COLOR_RGB2BGR)
    ok, encoded = cv2.imencode(".png", np.ascontiguousarray(pixels))
    if not ok:  # pragma: no cover - OpenCV fails only on unsupported input
        msg = f"could not encode a PNG of shape {image.shape}"
        raise ValueError(msg)
    return encoded.tobytes()


def write_png(path: str | os.PathLike[str], image: np.ndarray) -> None:
    """Write an image (see :func:`encode_png`) as PNG, atomically."""
    atomic_write_bytes(path, encode_png(image))


_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
#: Compressed bytes gathered before an IDAT chunk is written.
_IDAT_BYTES = 1 << 20


def _png_chunk(out: BinaryIO, kind: bytes, data: bytes) -> None:
    out.write(struct.pack(">I", len(data)))
    out.write(kind)
    out.write(data)
    out.write(struct.pack(">I", zlib.crc32(data, zlib.crc32(kind))))


def _sub_filtered(strip: np.ndarray) -> bytes:
    """PNG scanlines of a uint8 (rows, W, 3) strip with the Sub filter (type 1): each
    byte minus the byte of the pixel to its left, modulo 256."""
    rows = strip.reshape(strip.shape[0], -1)
    lines = np.empty((rows.shape[0], rows.shape[1] + 1), np.uint8)
    lines[:, 0] = 1
    lines[:, 1:4] = rows[:, :3]
    np.subtract(rows[:, 3:], rows[:, :-3], out=lines[:, 4:])  # uint8 arithmetic wraps
    return lines.tobytes()


def write_png_strips(out: BinaryIO, height: int, width: int, strips: Iterable[np.ndarray],
                     *, compress_level: int = 6) -> None:
    """Write an 8-bit RGB PNG of ``height`` x ``width`` from horizontal strips, top first,
    holding one strip (and zlib's window) at a time: the memory of a print does not
    grow with its size.

    Parameters
    ----------
    out : binary file
        Where the PNG goes (written sequentially, never sought).
    height, width : int
        The image's size; the strips' rows must add up to ``height``.
    strips : iterable of (R, width, 3) uint8 ndarray
    compress_level : int
        zlib level, 0 (none) .. 9 (smallest).

    Raises
    ------
    ValueError
        A strip of the wrong shape or dtype, or rows that do not add up to ``height``
        (the file written so far is incomplete: write to a temporary file).
    """
    if height < 1 or width < 1:
        msg = f"a PNG needs at least one pixel, got {height}x{width}"
        raise ValueError(msg)
    out.write(_PNG_SIGNATURE)
    _png_chunk(out, b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0))
    compressor = zlib.compressobj(compress_level)
    pending: list[bytes] = []
    size = rows = 0
    for strip in strips:
        if strip.dtype != np.uint8 or strip.ndim != 3 or strip.shape[1:] != (width, 3):
            msg = (f"expected uint8 strips of shape (rows, {width}, 3), got {strip.dtype} "
                   f"{strip.shape}")
            raise ValueError(msg)
        rows += strip.shape[0]
        if rows > height:
            msg = f"the strips have more than the {height} rows of the image"
            raise ValueError(msg)
        data = compressor.compress(_sub_filtered(strip))
        pending.append(data)
        size += len(data)
        if size >= _IDAT_BYTES:
            _png_chunk(out, b"IDAT", b"".join(pending))
            pending, size = [], 0
    if rows != height:
        msg = f"the strips have {rows} rows, the image {height}"
        raise ValueError(msg)
    pending.append(compressor.flush())
    _png_chunk(out, b"IDAT", b"".join(pending))
    _png_chunk(out, b"IEND", b"")
