"""Fuzzing the image-decoding path with damaged files.

Small valid JPEG, PNG, WebP, TIFF, GIF, BMP and HEIC files are made here and
then damaged by Hypothesis: truncated, bytes of the header region overwritten,
spliced with another file, and the width/height fields of the header patched
to zero, one or huge values (with the PNG header checksum recomputed, so that
the new size reaches the size checks). Whatever comes out:

- ``backend.services.images.inspect_image`` (the upload's header check) either
  returns a size within the pixel limit or raises ``InvalidInput``;
- ``worker.engine.io.read_image`` (targets, print renders) either returns a
  finite ``(M, N, 3)`` float32 image in [0, 1] or raises ``ImageDecodeError``, and
  so does ``decode_image(..., as_uint8=True)`` (the indexer's decode) with uint8.

Nothing else may escape and nothing may hang (the deadline). The examples are
derandomized, so CI runs the same ones every time.
"""

from __future__ import annotations

import io
import struct
import zlib
from collections.abc import Callable
from datetime import timedelta
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from PIL import Image

from backend.services.errors import InvalidInput
from backend.services.images import inspect_image
from tests.conftest import synthetic_photo
from tests.unit.worker.engine.test_io import _png_header_only
from worker.engine.io import ImageDecodeError, decode_image, read_image

MAX_PIXELS = 1_000_000
#: Damaged files tried per run (a few ms each).
EXAMPLES = 1000
#: Bytes at the start of a file that "header" mutations overwrite.
HEADER = 96
#: Interesting values for a width or height field.
SIZES = (0, 1, 2, 255, 256, 1001, 32767, 32768, 65535, 2**24, 2**31 - 1, 2**31, 2**32 - 1)


def _save(image: Image.Image, fmt: str, **options) -> bytes:
    buffer = io.BytesIO()
    image.save(buffer, format=fmt, **options)
    return buffer.getvalue()


def _heic(image: Image.Image) -> bytes | None:
    try:
        import pillow_heif

        buffer = io.BytesIO()
        pillow_heif.from_pillow(image).save(buffer, quality=80)
    except Exception:  # no HEVC encoder in this build
        return None
    return buffer.getvalue()


def _seeds() -> dict[str, bytes]:
    """One small valid file per format and interesting mode, by name."""
    rgb = Image.fromarray(synthetic_photo(16, 24, seed=7))
    rgba = rgb.convert("RGBA")
    rgba.putalpha(128)
    grey16 = Image.fromarray(np.arange(16 * 24, dtype=np.uint16).reshape(16, 24) * 170)
    frames = [rgb, rgb.transpose(Image.Transpose.FLIP_LEFT_RIGHT)]
    exif = Image.Exif()
    exif[0x0112] = 6  # rotated: the EXIF path is exercised too
    seeds = {
        "baseline.jpg": _save(rgb, "JPEG", quality=80, exif=exif),
        "progressive.jpg": _save(rgb, "JPEG", quality=80, progressive=True),
        "cmyk.jpg": _save(rgb.convert("CMYK"), "JPEG", quality=80),
        "rgb.png": _save(rgb, "PNG"),
        "rgba.png": _save(rgba, "PNG"),
        "grey16.png": _save(grey16, "PNG"),
        "palette.png": _save(rgb.convert("P"), "PNG", transparency=0),
        "lossy.webp": _save(rgb, "WEBP", quality=80),
        "lossless.webp": _save(rgba, "WEBP", lossless=True),
        "raw.tif": _save(rgb, "TIFF"),
        "lzw.tif": _save(rgba, "TIFF", compression="tiff_lzw"),
        "float.tif": _save(Image.fromarray(np.linspace(0, 1, 16 * 24, dtype=np.float32)
                                           .reshape(16, 24)), "TIFF"),
        "animated.gif": _save(frames[0], "GIF", save_all=True, append_images=frames[1:],
                              duration=50, loop=0),
        "rgb.bmp": _save(rgb, "BMP"),
    }
    heic = _heic(rgb)
    if heic is not None:
        seeds["photo.heic"] = heic
    return seeds


SEEDS = _seeds()


# -------------------------------------------------------------- where the size is stored

def _png_fields(data: bytes) -> list[tuple[int, int, str]]:
    return [(16, 4, "big"), (20, 4, "big")] if data[12:16] == b"IHDR" else []


def _jpeg_fields(data: bytes) -> list[tuple[int, int, str]]:
    for marker in (b"\xff\xc0", b"\xff\xc1", b"\xff\xc2"):
        at = data.find(marker)
        if at >= 0:
            return [(at + 5, 2, "big"), (at + 7, 2, "big")]
    return []


def _tiff_fields(data: bytes) -> list[tuple[int, int, str]]:
    order = "little" if data[:2] == b"II" else "big"
    ifd = int.from_bytes(data[4:8], order)
    if ifd + 2 > len(data):
        return []
    fields = []
    for i in range(int.from_bytes(data[ifd:ifd + 2], order)):
        entry = ifd + 2 + 12 * i
        tag = int.from_bytes(data[entry:entry + 2], order)
        kind = int.from_bytes(data[entry + 2:entry + 4], order)
        if tag in (256, 257):  # ImageWidth, ImageLength: SHORT (3) or LONG (4)
            fields.append((entry + 8, 2 if kind == 3 else 4, order))
    return fields


def _webp_fields(data: bytes) -> list[tuple[int, int, str]]:
    at = data.find(b"\x9d\x01\x2a")  # the VP8 key frame start code, then 14-bit sizes
    return [(at + 3, 2, "little"), (at + 5, 2, "little")] if at >= 0 else []


def _heic_fields(data: bytes) -> list[tuple[int, int, str]]:
    at = data.find(b"ispe")  # image spatial extents: version/flags, width, height
    return [(at + 8, 4, "big"), (at + 12, 4, "big")] if at >= 0 else []


SIZE_FIELDS: dict[str, Callable[[bytes], list[tuple[int, int, str]]]] = {
    ".png": _png_fields,
    ".jpg": _jpeg_fields,
    ".tif": _tiff_fields,
    ".webp": _webp_fields,
    ".heic": _heic_fields,
    ".gif": lambda data: [(6, 2, "little"), (8, 2, "little")],  # logical screen
    ".bmp": lambda data: [(18, 4, "little"), (22, 4, "little")],  # signed in the file
}


def _fix_png_header_crc(data: bytearray) -> None:
    if data[12:16] == b"IHDR" and len(data) >= 33:
        data[29:33] = struct.pack(">I", zlib.crc32(bytes(data[12:29])) & 0xFFFFFFFF)


# -------------------------------------------------------------- mutations

@st.composite
def damaged_files(draw: st.DrawFn) -> tuple[str, bytes]:
    """A seed file with one to three mutations applied: (seed name, bytes)."""
    name = draw(st.sampled_from(sorted(SEEDS)))
    data = bytearray(SEEDS[name])
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(["size", "header", "truncate", "splice", "insert"]))
        if kind == "size":
            fields = SIZE_FIELDS[Path(name).suffix](bytes(data))
            if not fields:
                continue
            offset, width, order = draw(st.sampled_from(fields))
            value = draw(st.sampled_from(SIZES) | st.integers(0, 2 ** (8 * width) - 1))
            data[offset:offset + width] = (value % 2 ** (8 * width)).to_bytes(width, order)
            if draw(st.booleans()):
                _fix_png_header_crc(data)
        elif kind == "header" and data:
            at = draw(st.integers(0, min(len(data), HEADER) - 1))
            data[at] = draw(st.sampled_from([0x00, 0xFF, data[at] ^ 0x80]) | st.integers(0, 255))
        elif kind == "truncate":
            data = data[:draw(st.integers(0, len(data)))]
        elif kind == "splice":
            other = SEEDS[draw(st.sampled_from(sorted(SEEDS)))]
            cut = draw(st.integers(0, len(data)))
            data = data[:cut] + other[draw(st.integers(0, len(other))):]
        elif kind == "insert":
            at = draw(st.integers(0, len(data)))
            data[at:at] = draw(st.binary(min_size=1, max_size=16))
    return name, bytes(data)


@pytest.fixture(scope="module")
def scratch(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("fuzz") / "upload"


def test_every_format_has_a_seed_whose_size_can_be_patched() -> None:
    expected = {".jpg", ".png", ".webp", ".tif", ".gif", ".bmp"}
    assert expected <= {Path(name).suffix for name in SEEDS}
    for name, data in SEEDS.items():
        assert read_image(data).shape[2] == 3, name
        suffix = Path(name).suffix
        if name != "lossless.webp":  # VP8L packs its size into 14-bit fields
            assert len(SIZE_FIELDS[suffix](data)) == 2, name


@pytest.mark.filterwarnings("ignore::UserWarning")  # Pillow on damaged EXIF, TIFF tags
@settings(max_examples=EXAMPLES, deadline=timedelta(seconds=5), derandomize=True,
          database=None, suppress_health_check=[HealthCheck.too_slow])
@given(damaged_files(), st.sampled_from([None, 8]))
def test_damaged_files_fail_only_with_the_documented_errors(
    scratch: Path, damaged: tuple[str, bytes], min_long_side: int | None
) -> None:
    name, data = damaged
    scratch.write_bytes(data)
    try:
        info = inspect_image(scratch, max_pixels=MAX_PIXELS)
    except InvalidInput as exc:
        assert exc.message and exc.status == 422
    else:
        assert info.width >= 1 and info.height >= 1
        assert info.width * info.height <= MAX_PIXELS
    try:
        pixels = read_image(data, max_pixels=MAX_PIXELS, min_long_side=min_long_side)
    except ImageDecodeError as exc:
        assert str(exc)
    else:
        assert pixels.dtype == np.float32 and pixels.ndim == 3 and pixels.shape[2] == 3
        assert pixels.shape[0] * pixels.shape[1] <= MAX_PIXELS
        assert np.isfinite(pixels).all(), f"{name}: non-finite pixels"
        assert pixels.min() >= 0.0 and pixels.max() <= 1.0, f"{name}: out of [0, 1]"
    try:  # the indexer's own path: 8-bit pixels
        decoded = decode_image(data, max_pixels=MAX_PIXELS, min_long_side=min_long_side,
                               as_uint8=True)
    except ImageDecodeError as exc:
        assert str(exc)
    else:
        assert decoded.pixels.dtype == np.uint8 and decoded.pixels.shape[2] == 3
        assert decoded.height >= 1 and decoded.width >= 1


# -------------------------------------------------------------- what the fuzzer found

def test_a_heic_size_libheif_refuses_is_a_decode_error() -> None:
    if "photo.heic" not in SEEDS:
        pytest.skip("pillow-heif cannot encode HEIC here")
    data = bytearray(SEEDS["photo.heic"])
    (width_at, _, _), _ = _heic_fields(bytes(data))
    data[width_at:width_at + 4] = (2**31 - 1).to_bytes(4, "big")  # libheif: RuntimeError
    with pytest.raises(ImageDecodeError, match="corrupt HEIF"):
        read_image(bytes(data))


def test_non_finite_float_tiff_pixels_become_black_or_white() -> None:
    grey = np.array([[np.nan, np.inf, -np.inf, 2.0, -1.0, 0.25]], dtype=np.float32)
    pixels = read_image(_save(Image.fromarray(grey), "TIFF"))
    np.testing.assert_array_equal(pixels[0, :, 0], [0.0, 1.0, 0.0, 1.0, 0.0, 0.25])


def test_sizes_over_pillows_bomb_warning_but_within_the_limit_pass_the_header_check(
    tmp_path: Path,
) -> None:
    path = tmp_path / "big.png"
    path.write_bytes(_png_header_only(9500, 9500))  # 90.25 MP: Pillow warns from 89.5 MP
    info = inspect_image(path, max_pixels=100_000_000)
    assert (info.format, info.width, info.height) == ("PNG", 9500, 9500)
    with pytest.raises(InvalidInput, match="over the limit of 90,000,000"):
        inspect_image(path, max_pixels=90_000_000)
    path.write_bytes(_png_header_only(20000, 20000))  # over twice Pillow's limit
    with pytest.raises(InvalidInput, match=r"too many pixels \(limit 100,000,000\)"):
        inspect_image(path, max_pixels=100_000_000)
