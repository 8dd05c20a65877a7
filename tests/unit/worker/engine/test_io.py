"""Tests of worker.engine.io: decoding every kind of photo file, atomic writes."""

from __future__ import annotations

import io
import struct
import zlib
from pathlib import Path

import cv2
import numpy as np
import pytest
from PIL import Image, ImageCms, ImageFile

from tests.conftest import save_image, synthetic_photo
from worker.engine.io import (
    IMAGE_SUFFIXES,
    ImageDecodeError,
    atomic_open,
    atomic_write_bytes,
    decode_image,
    encode_jpeg,
    is_image_name,
    read_image,
    write_png,
    write_png_strips,
)


def _jpeg_bytes(pixels: np.ndarray, **options: object) -> bytes:
    buffer = io.BytesIO()
    Image.fromarray(pixels).save(buffer, format="JPEG", **options)
    return buffer.getvalue()


def _png_header_only(width: int, height: int) -> bytes:
    """A PNG whose header declares ``width x height`` but whose pixel data is junk."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        crc = zlib.crc32(kind + data) & 0xFFFFFFFF
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", crc)

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", b"junk")


def _landscape_pattern() -> np.ndarray:
    """60 wide x 40 high: left third red, the rest blue, a green block at the top-left."""
    pixels = np.zeros((40, 60, 3), dtype=np.uint8)
    pixels[:, :20] = (255, 0, 0)
    pixels[:, 20:] = (0, 0, 255)
    pixels[:10, :10] = (0, 255, 0)
    return pixels


def _mean(region: np.ndarray) -> np.ndarray:
    return region.reshape(-1, 3).mean(axis=0)


# --------------------------------------------------------------------------- decoding


def test_read_image_returns_float_rgb_in_unit_range(tmp_path: Path) -> None:
    pixels = synthetic_photo(40, 50, seed=1)
    path = save_image(tmp_path / "a.png", pixels)
    image = read_image(path)
    assert image.dtype == np.float32
    assert image.shape == (40, 50, 3)
    np.testing.assert_allclose(image, pixels / 255.0, atol=1e-6)
    # bytes and str sources decode the same
    np.testing.assert_array_equal(read_image(path.read_bytes()), image)
    np.testing.assert_array_equal(read_image(str(path)), image)


@pytest.mark.parametrize("orientation", [6, 8])
def test_exif_rotated_jpeg_comes_out_upright(tmp_path: Path, orientation: int) -> None:
    exif = Image.Exif()
    exif[0x0112] = orientation
    path = save_image(tmp_path / "rotated.jpg", _landscape_pattern(), quality=95, exif=exif)
    decoded = decode_image(path)
    image = decoded.pixels
    # stored 60 wide x 40 high -> displayed 40 wide x 60 high
    assert image.shape == (60, 40, 3)
    assert (decoded.height, decoded.width) == (60, 40)
    red, green, blue = np.eye(3)
    if orientation == 6:
        # rotated 90 degrees clockwise: the left edge goes to the top, top-left to top-right
        strip, rest, corner = image[12:18], image[25:], image[:8, -8:]
    else:
        # rotated 90 degrees counter-clockwise: the left edge goes to the bottom,
        # top-left to bottom-left
        strip, rest, corner = image[42:48], image[:35], image[-8:, :8]
    assert np.abs(_mean(strip) - red).max() < 0.1
    assert np.abs(_mean(rest) - blue).max() < 0.1
    assert np.abs(_mean(corner) - green).max() < 0.15


def test_cmyk_jpeg_is_converted_to_rgb(tmp_path: Path) -> None:
    cmyk = np.zeros((16, 16, 4), dtype=np.uint8)
    cmyk[:, :8, 0] = 255  # cyan
    cmyk[:, 8:, 1] = 255  # magenta
    path = save_image(tmp_path / "cmyk.jpg", Image.fromarray(cmyk, mode="CMYK"), quality=95)
    assert Image.open(path).mode == "CMYK"
    image = read_image(path)
    assert image.shape == (16, 16, 3)
    np.testing.assert_allclose(_mean(image[:, :6]), [0, 1, 1], atol=0.06)
    np.testing.assert_allclose(_mean(image[:, 10:]), [1, 0, 1], atol=0.06)


def test_palette_png_with_transparency_is_composited_over_white(tmp_path: Path) -> None:
    indices = np.zeros((8, 8), dtype=np.uint8)
    indices[:, 4:] = 1
    palette_image = Image.fromarray(indices, mode="P")
    palette_image.putpalette([0, 0, 0, 255, 0, 0] + [0] * 762)
    path = save_image(tmp_path / "p.png", palette_image, transparency=0)
    assert Image.open(path).mode == "P"
    image = read_image(path)
    np.testing.assert_allclose(image[:, :4], 1.0)  # transparent black -> white
    np.testing.assert_allclose(image[:, 4:], np.broadcast_to([1.0, 0, 0], (8, 4, 3)))


def test_rgba_is_composited_over_white(tmp_path: Path) -> None:
    rgba = np.zeros((4, 6, 4), dtype=np.uint8)
    rgba[:, :2] = (0, 0, 0, 0)  # transparent -> white
    rgba[:, 2:4] = (0, 0, 0, 255)  # opaque black
    rgba[:, 4:] = (0, 0, 255, 51)  # blue at 20 %
    path = save_image(tmp_path / "rgba.png", Image.fromarray(rgba, mode="RGBA"))
    image = read_image(path)
    np.testing.assert_allclose(image[:, :2], 1.0)
    np.testing.assert_allclose(image[:, 2:4], 0.0)
    np.testing.assert_allclose(image[0, 4], [0.8, 0.8, 1.0], atol=1e-3)


def test_sixteen_bit_grey_png_is_not_clipped(tmp_path: Path) -> None:
    grey = np.full((4, 4), 32768, dtype=np.uint16)
    grey[0, 0] = 32769
    grey[1, 1] = 65535
    grey[2, 2] = 1000
    path = tmp_path / "grey16.png"
    assert cv2.imwrite(str(path), grey)
    assert Image.open(path).mode.startswith("I")
    image = read_image(path)
    assert image.shape == (4, 4, 3)
    np.testing.assert_allclose(image[3, 3], 32768 / 65535, atol=1e-6)
    assert image[3, 3, 0] == pytest.approx(0.5, abs=1e-3)
    # full 16-bit precision: one level apart reads apart
    assert image[0, 0, 0] - image[3, 3, 0] == pytest.approx(1 / 65535, rel=1e-3)
    assert image[1, 1, 0] == pytest.approx(1.0)
    assert image[2, 2, 0] == pytest.approx(1000 / 65535, rel=1e-4)


def test_greyscale_and_bilevel_images_become_three_equal_channels(tmp_path: Path) -> None:
    grey = np.arange(64, dtype=np.uint8).reshape(8, 8) * 4
    image = read_image(save_image(tmp_path / "l.png", grey))
    assert image.shape == (8, 8, 3)
    np.testing.assert_allclose(image[..., 0], grey / 255.0, atol=1e-6)
    np.testing.assert_array_equal(image[..., 0], image[..., 2])
    bilevel = Image.fromarray(grey > 100).convert("1")
    image = read_image(save_image(tmp_path / "one.png", bilevel))
    np.testing.assert_array_equal(image[..., 1], (grey > 100).astype(np.float32))


def test_animated_gif_gives_its_first_frame(tmp_path: Path) -> None:
    red = Image.new("RGB", (10, 10), (255, 0, 0))
    blue = Image.new("RGB", (10, 10), (0, 0, 255))
    path = tmp_path / "anim.gif"
    red.save(path, save_all=True, append_images=[blue], duration=100, loop=0)
    assert Image.open(path).n_frames == 2
    image = read_image(path)
    np.testing.assert_allclose(_mean(image), [1, 0, 0], atol=0.02)


def test_broken_and_srgb_icc_profiles_are_harmless(tmp_path: Path) -> None:
    pixels = synthetic_photo(16, 16, seed=2)
    plain = read_image(save_image(tmp_path / "plain.png", pixels))
    srgb = ImageCms.ImageCmsProfile(ImageCms.createProfile("sRGB")).tobytes()
    tagged = read_image(save_image(tmp_path / "srgb.png", pixels, icc_profile=srgb))
    np.testing.assert_allclose(tagged, plain, atol=2 / 255)
    broken = read_image(save_image(tmp_path / "broken.png", pixels, icc_profile=b"not a profile"))
    np.testing.assert_array_equal(broken, plain)


def _linear_rgb_profile() -> bytes:
    """A minimal ICC v2 display profile: sRGB primaries with a linear (gamma 1) curve."""

    def s15(*values: float) -> bytes:
        return b"".join(struct.pack(">i", round(v * 65536)) for v in values)

    description = b"linear sRGB\0"
    tags = {
        b"desc": b"desc\0\0\0\0" + struct.pack(">I", len(description)) + description
        + b"\0" * 8 + b"\0\0\0" + b"\0" * 67,
        b"cprt": b"text\0\0\0\0no copyright\0",
        b"wtpt": b"XYZ \0\0\0\0" + s15(0.9642, 1.0, 0.8249),
        b"rXYZ": b"XYZ \0\0\0\0" + s15(0.4361, 0.2225, 0.0139),
        b"gXYZ": b"XYZ \0\0\0\0" + s15(0.3851, 0.7169, 0.0971),
        b"bXYZ": b"XYZ \0\0\0\0" + s15(0.1431, 0.0606, 0.7141),
        b"rTRC": b"curv\0\0\0\0" + struct.pack(">IH", 1, 0x0100) + b"\0\0",
    }
    tags[b"gTRC"] = tags[b"bTRC"] = tags[b"rTRC"]
    offset = 128 + 4 + 12 * len(tags)
    table, data = [], b""
    for signature, payload in tags.items():
        payload += b"\0" * (-len(payload) % 4)
        table.append(struct.pack(">4sII", signature, offset + len(data), len(payload)))
        data += payload
    size = offset + len(data)
    header = (struct.pack(">I4sI4s4s4s", size, b"\0" * 4, 0x02100000, b"mntr", b"RGB ", b"XYZ ")
              + b"\0" * 12 + b"acsp" + b"\0" * 24 + struct.pack(">I", 0)
              + s15(0.9642, 1.0, 0.8249))
    header += b"\0" * (128 - len(header))
    return header + struct.pack(">I", len(tags)) + b"".join(table) + data


def test_embedded_icc_profile_is_converted_to_srgb(tmp_path: Path) -> None:
    grey = np.full((8, 8, 3), 128, dtype=np.uint8)
    path = save_image(tmp_path / "linear.png", grey, icc_profile=_linear_rgb_profile())
    image = read_image(path)
    # linear 0.502 is sRGB-encoded 0.735: the profile was applied
    np.testing.assert_allclose(image, 0.735, atol=0.01)
    assert read_image(save_image(tmp_path / "plain.png", grey))[0, 0, 0] == pytest.approx(
        128 / 255
    )


def test_heif_decodes_when_an_encoder_is_available(tmp_path: Path) -> None:
    pillow_heif = pytest.importorskip("pillow_heif")
    pixels = synthetic_photo(32, 48, seed=3)
    path = tmp_path / "photo.heic"
    try:
        pillow_heif.from_bytes(mode="RGB", size=(48, 32), data=pixels.tobytes()).save(
            path, quality=95
        )
    except Exception as exc:  # no HEVC encoder in this build
        pytest.skip(f"cannot encode HEIF here: {exc}")
    image = read_image(path)
    assert image.shape == (32, 48, 3)
    assert np.abs(image - pixels / 255.0).mean() < 0.05


# --------------------------------------------------------------------------- limits, errors


def test_oversize_image_is_rejected_from_its_header_before_decoding(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    data = _png_header_only(3000, 40000)

    def no_decoding(self: ImageFile.ImageFile) -> None:
        raise AssertionError("decoded an oversize image")

    monkeypatch.setattr(ImageFile.ImageFile, "load", no_decoding)
    with pytest.raises(ImageDecodeError, match=r"^3000x40000 = 120\.0 MP exceeds the limit "
                                                 r"of 100\.0 MP$"):
        read_image(data)
    with pytest.raises(ImageDecodeError, match="exceeds the limit of 0.1 MP"):
        read_image(_png_header_only(400, 300), max_pixels=100_000)


def test_pillow_bomb_limit_becomes_a_decode_error() -> None:
    data = _png_header_only(20000, 20000)  # 400 MP: above Pillow's own hard limit
    with pytest.raises(ImageDecodeError, match="400.0 MP exceeds the limit of 100.0 MP"):
        read_image(data)
    with pytest.raises(ImageDecodeError, match="400.0 MP exceeds Pillow"):
        read_image(data, max_pixels=10**9)


def test_pixel_limit_is_not_set_globally() -> None:
    before = Image.MAX_IMAGE_PIXELS
    with pytest.raises(ImageDecodeError):
        read_image(_png_header_only(400, 300), max_pixels=10)
    assert before == Image.MAX_IMAGE_PIXELS


@pytest.mark.parametrize(
    ("make", "reason"),
    [
        (lambda jpeg: b"", "empty file"),
        (lambda jpeg: b"just some text, not a picture\n" * 4, "not an image"),
        (lambda jpeg: jpeg[: len(jpeg) // 2], "truncated or corrupt JPEG"),
        (lambda jpeg: jpeg[:40], "truncated or corrupt JPEG"),
        (lambda jpeg: _png_header_only(20, 20), "truncated or corrupt PNG"),
        (lambda jpeg: _png_header_only(0, 20), "PNG"),
    ],
    ids=["empty", "text", "truncated", "header-only", "junk-pixels", "zero-size"],
)
def test_unusable_files_raise_decode_errors(tmp_path: Path, make, reason: str) -> None:
    data = make(_jpeg_bytes(synthetic_photo(64, 64, seed=4)))
    path = tmp_path / "bad.jpg"
    path.write_bytes(data)
    for source in (path, data):
        with pytest.raises(ImageDecodeError, match=reason):
            read_image(source)
    assert issubclass(ImageDecodeError, ValueError)


def test_missing_file_is_a_decode_error(tmp_path: Path) -> None:
    with pytest.raises(ImageDecodeError, match="cannot read file"):
        read_image(tmp_path / "nowhere.jpg")
    (tmp_path / "folder.jpg").mkdir()
    with pytest.raises(ImageDecodeError, match="cannot read file"):
        read_image(tmp_path / "folder.jpg")


def test_bad_arguments_raise_value_error() -> None:
    with pytest.raises(ValueError, match="max_pixels"):
        read_image(b"x", max_pixels=0)
    with pytest.raises(ValueError, match="min_long_side"):
        read_image(b"x", min_long_side=0)


# --------------------------------------------------------------------------- draft decoding


@pytest.mark.parametrize(
    ("min_long_side", "expected"),
    [(1, 250), (250, 250), (251, 500), (300, 500), (500, 500), (501, 1000), (1000, 1000)],
)
def test_draft_decoding_is_smaller_but_never_below_min_long_side(
    min_long_side: int, expected: int
) -> None:
    rng = np.random.default_rng(5)
    small = (rng.random((15, 20, 3)) * 255).astype(np.uint8)
    big = cv2.resize(small, (2000, 1500), interpolation=cv2.INTER_CUBIC)
    data = _jpeg_bytes(big, quality=85)
    decoded = decode_image(data, min_long_side=min_long_side)
    long_side = max(decoded.pixels.shape[:2])
    assert long_side >= min_long_side
    assert long_side == expected  # the smallest DCT scale (1/8 .. 1/2) that is large enough
    assert (decoded.height, decoded.width) == (1500, 2000)  # the original's size
    # the reduced decode is the same picture
    full = read_image(data)
    shrunk = cv2.resize(full, decoded.pixels.shape[1::-1], interpolation=cv2.INTER_AREA)
    assert np.abs(shrunk - decoded.pixels).mean() < 0.02


def test_draft_keeps_full_size_when_not_larger_than_needed() -> None:
    data = _jpeg_bytes(synthetic_photo(300, 400, seed=6))
    assert read_image(data, min_long_side=201).shape == (300, 400, 3)
    assert read_image(data, min_long_side=400).shape == (300, 400, 3)
    assert read_image(data, min_long_side=4000).shape == (300, 400, 3)


def test_draft_and_exif_rotation_combine(tmp_path: Path) -> None:
    exif = Image.Exif()
    exif[0x0112] = 6
    big = cv2.resize(_landscape_pattern(), (1200, 800), interpolation=cv2.INTER_NEAREST)
    path = save_image(tmp_path / "big-rotated.jpg", big, quality=90, exif=exif)
    decoded = decode_image(path, min_long_side=300)
    assert (decoded.height, decoded.width) == (1200, 800)
    rows, cols = decoded.pixels.shape[:2]
    assert rows > cols >= 200 and rows >= 300 and rows < 1200


def test_image_suffixes_are_case_insensitive() -> None:
    assert {".jpg", ".jpeg", ".png", ".webp", ".tif", ".tiff", ".bmp", ".gif", ".heic",
            ".heif"} == set(IMAGE_SUFFIXES)
    assert is_image_name("holiday/IMG_0001.JPG")
    assert is_image_name("scan.Tiff")
    assert not is_image_name("notes.txt")
    assert not is_image_name("jpg")


# --------------------------------------------------------------------------- writing


def test_atomic_write_replaces_whole_files(tmp_path: Path) -> None:
    target = tmp_path / "out.bin"
    atomic_write_bytes(target, b"first")
    atomic_write_bytes(target, b"second version")
    assert target.read_bytes() == b"second version"
    assert [p.name for p in tmp_path.iterdir()] == ["out.bin"]


def test_atomic_open_leaves_nothing_half_written_on_error(tmp_path: Path) -> None:
    target = tmp_path / "out.bin"
    target.write_bytes(b"old")
    with pytest.raises(RuntimeError, match="boom"), atomic_open(target, "wb") as handle:
        handle.write(b"partial new content")
        raise RuntimeError("boom")
    assert target.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["out.bin"]
    with atomic_open(tmp_path / "new.bin", "wb") as handle:
        handle.write(b"x")
        assert not (tmp_path / "new.bin").exists()  # invisible until complete
    assert (tmp_path / "new.bin").read_bytes() == b"x"


def test_write_png_round_trips(tmp_path: Path) -> None:
    rgb = synthetic_photo(12, 10, seed=7).astype(np.float32) / 255
    write_png(tmp_path / "rgb.png", rgb)
    np.testing.assert_allclose(read_image(tmp_path / "rgb.png"), rgb, atol=1e-6)
    grey = np.linspace(0, 1, 30, dtype=np.float32).reshape(5, 6)
    write_png(tmp_path / "grey.png", grey)
    np.testing.assert_allclose(read_image(tmp_path / "grey.png")[..., 0], grey, atol=0.5 / 255)
    labels = np.arange(30, dtype=np.uint16).reshape(5, 6) * 2000
    write_png(tmp_path / "labels.png", labels)
    np.testing.assert_array_equal(
        cv2.imread(str(tmp_path / "labels.png"), cv2.IMREAD_UNCHANGED), labels
    )
    mask = labels > 20000
    write_png(tmp_path / "mask.png", mask)
    np.testing.assert_array_equal(np.asarray(Image.open(tmp_path / "mask.png")), mask * 255)
    with pytest.raises(ValueError, match="dtype"):
        write_png(tmp_path / "bad.png", labels.astype(np.int64))
    with pytest.raises(ValueError, match="shape"):
        write_png(tmp_path / "bad.png", np.zeros((4, 4, 2)))


def test_png_written_in_strips_decodes_to_the_image_bit_for_bit() -> None:
    image = np.concatenate([synthetic_photo(37, 23, seed=s) for s in range(3)])  # 111 rows
    image[0, 0] = (255, 0, 1)  # the Sub filter wraps around: 0 - 255, 1 - 0
    image[0, 1] = (0, 255, 0)
    out = io.BytesIO()
    strips = [image[top:top + 16] for top in range(0, image.shape[0], 16)]  # last one short
    write_png_strips(out, image.shape[0], image.shape[1], strips, compress_level=1)
    Image.open(io.BytesIO(out.getvalue())).verify()  # every chunk's CRC
    decoded = Image.open(io.BytesIO(out.getvalue()))
    assert decoded.mode == "RGB" and decoded.size == (23, 111)
    np.testing.assert_array_equal(np.asarray(decoded), image)


def test_png_strips_that_do_not_make_the_image_are_refused() -> None:
    strip = np.zeros((4, 5, 3), np.uint8)
    with pytest.raises(ValueError, match="have 4 rows, the image 8"):
        write_png_strips(io.BytesIO(), 8, 5, [strip])
    with pytest.raises(ValueError, match="more than the 3 rows"):
        write_png_strips(io.BytesIO(), 3, 5, [strip])
    with pytest.raises(ValueError, match=r"shape \(rows, 6, 3\)"):
        write_png_strips(io.BytesIO(), 4, 6, [strip])
    with pytest.raises(ValueError, match="uint8"):
        write_png_strips(io.BytesIO(), 4, 5, [strip.astype(np.float32)])
    with pytest.raises(ValueError, match="at least one pixel"):
        write_png_strips(io.BytesIO(), 0, 5, [])


def test_encode_jpeg_decodes_back_to_the_image() -> None:
    rgb = synthetic_photo(48, 64, seed=8).astype(np.float32) / 255
    data = encode_jpeg(rgb, 90)
    assert data[:3] == b"\xff\xd8\xff"
    assert np.abs(read_image(data) - rgb).mean() < 0.03
    assert len(encode_jpeg(rgb, 30)) < len(data)
    with pytest.raises(ValueError, match="quality"):
        encode_jpeg(rgb, 0)
