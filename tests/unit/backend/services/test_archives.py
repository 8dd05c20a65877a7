from __future__ import annotations

import contextlib
import io
import random
import stat
import struct
import zipfile
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import pytest

from backend.services.archives import (
    NESTED_ARCHIVE,
    UNSAFE_PATH,
    ArchiveError,
    ArchiveLimits,
    Member,
    MemberCorrupt,
    MemberTooLarge,
    is_zip,
    iter_members,
)

# Byte layouts of the zip headers (APPNOTE 4.3.7 and 4.3.12) and where the
# patched fields sit in them, so tests can make the directory say what it likes.
LOCAL = struct.Struct("<4s2B4HL2L2H")
CENTRAL = struct.Struct("<4s4B4HL2L5H2L")
END = struct.Struct("<4s4H2LH")
LOCAL_FIELDS = {"flag_bits": 3, "compress_type": 4, "CRC": 7, "compress_size": 8, "file_size": 9}
CENTRAL_FIELDS = {
    "flag_bits": 5,
    "compress_type": 6,
    "CRC": 9,
    "compress_size": 10,
    "file_size": 11,
}

Entry = tuple[str | zipfile.ZipInfo, bytes]


def noise(size: int, seed: int = 0) -> bytes:
    """Incompressible bytes (compression ratio about 1)."""
    return random.Random(seed).randbytes(size)


def build(path: Path, entries: Sequence[Entry], *, compression: int = zipfile.ZIP_DEFLATED) -> Path:
    with zipfile.ZipFile(path, "w", compression=compression) as archive:
        for name, data in entries:
            archive.writestr(name, data)
    return path


def patch(path: Path, name: str, *, central_only: bool = False, **fields: int) -> None:
    """Overwrite header fields of member ``name``, as a hand-crafted archive would."""
    data = bytearray(path.read_bytes())
    end = data.rindex(b"PK\x05\x06")
    _, _, _, _, count, _, offset, _ = END.unpack_from(data, end)
    for _ in range(count):
        record = list(CENTRAL.unpack_from(data, offset))
        length, extra, comment = record[12:15]
        start = offset + CENTRAL.size
        if data[start : start + length].decode() == name:
            for key, value in fields.items():
                record[CENTRAL_FIELDS[key]] = value
            CENTRAL.pack_into(data, offset, *record)
            if not central_only:
                local_at = record[18]
                local = list(LOCAL.unpack_from(data, local_at))
                for key, value in fields.items():
                    local[LOCAL_FIELDS[key]] = value
                LOCAL.pack_into(data, local_at, *local)
            path.write_bytes(bytes(data))
            return
        offset = start + length + extra + comment
    msg = f"no member {name!r} in {path}"
    raise LookupError(msg)


def info(name: str, *, mode: int = 0, compression: int = zipfile.ZIP_STORED) -> zipfile.ZipInfo:
    entry = zipfile.ZipInfo(name, date_time=(2024, 5, 1, 12, 0, 0))
    entry.create_system = 3
    entry.external_attr = mode << 16
    entry.compress_type = compression
    return entry


def members(archive: Path | zipfile.ZipFile, **limits: Any) -> list[Member]:
    return list(iter_members(archive, ArchiveLimits(**limits)))


@contextlib.contextmanager
def open_members(path: Path, **limits: Any) -> Iterator[list[Member]]:
    """The members of the archive at ``path``, kept open for reading."""
    with zipfile.ZipFile(path) as archive:
        yield members(archive, **limits)


def reasons(archive: Path, **limits: Any) -> dict[str, str | None]:
    return {member.name: member.reason for member in members(archive, **limits)}


def read_all(member: Member) -> bytes:
    with member.open() as stream:
        return stream.read()


# -- magic numbers -------------------------------------------------------------


def test_is_zip_recognises_zip_and_empty_zip(tmp_path: Path) -> None:
    full = build(tmp_path / "a.zip", [("a.jpg", b"x")]).read_bytes()
    empty = build(tmp_path / "empty.zip", []).read_bytes()
    assert is_zip(full[:4])
    assert is_zip(full)
    assert is_zip(memoryview(empty))
    assert empty.startswith(b"PK\x05\x06")


@pytest.mark.parametrize(
    "head",
    [b"", b"PK", b"PK\x03", b"\xff\xd8\xff\xe0", b"\x89PNG\r\n", b"PK\x01\x02", b"Rar!\x1a\x07"],
)
def test_is_zip_rejects_other_bytes(head: bytes) -> None:
    assert not is_zip(head)


# -- good members --------------------------------------------------------------


@pytest.mark.parametrize(
    "compression",
    [zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED, zipfile.ZIP_BZIP2, zipfile.ZIP_LZMA],
)
def test_good_members_are_yielded_in_order_and_read_byte_equal(
    tmp_path: Path, compression: int
) -> None:
    contents = {
        "holiday/img1.jpg": noise(70_000, seed=1),
        "img0.png": b"\x89PNG" + noise(3000, seed=2),
        "holiday/deeper/ünïcode.heic": noise(10, seed=3),
        "empty.jpg": b"",
    }
    path = build(tmp_path / "photos.zip", list(contents.items()), compression=compression)
    with open_members(path) as found:
        assert [m.name for m in found] == list(contents)
        assert all(m.reason is None for m in found)
        assert {m.name: read_all(m) for m in found} == contents


def test_reads_in_small_pieces(tmp_path: Path) -> None:
    data = noise(10_000)
    path = build(tmp_path / "a.zip", [("a.jpg", data)])
    with open_members(path) as (member,), member.open() as stream:
        pieces = iter(lambda: stream.read(999), b"")
        assert b"".join(pieces) == data


def test_accepts_an_open_zipfile_and_leaves_it_open(tmp_path: Path) -> None:
    path = build(tmp_path / "a.zip", [("a.jpg", b"abc"), ("b.jpg", b"def")])
    with zipfile.ZipFile(path) as archive:
        found = members(archive)
        assert archive.fp is not None
        assert [read_all(m) for m in found] == [b"abc", b"def"]


def test_accepts_a_binary_file_object(tmp_path: Path) -> None:
    path = build(tmp_path / "a.zip", [("a.jpg", b"abc")])
    found = list(iter_members(io.BytesIO(path.read_bytes())))
    assert [m.name for m in found] == ["a.jpg"]


def test_streams_opened_while_iterating_a_path_outlive_the_iteration(tmp_path: Path) -> None:
    contents = [("a.jpg", noise(5000, 1)), ("b.jpg", noise(5000, 2))]
    path = build(tmp_path / "a.zip", contents)
    found = []
    streams = []
    for member in iter_members(path):
        found.append(member)
        streams.append(member.open())
    assert [s.read() for s in streams] == [data for _, data in contents]
    for stream in streams:
        stream.close()
    # Opening once the archive the iteration opened is closed: a clear error.
    with pytest.raises(ValueError, match="closed: open members while iterating"):
        found[0].open()


def test_display_name_uses_slashes_and_hides_control_characters(tmp_path: Path) -> None:
    path = build(tmp_path / "a.zip", [("holiday\\img1.jpg", b"x"), ("evil\x1b[2J.jpg", b"y")])
    assert [m.name for m in members(path)] == ["holiday/img1.jpg", "evil\ufffd[2J.jpg"]


# -- silently skipped ----------------------------------------------------------


def test_directories_are_skipped_silently(tmp_path: Path) -> None:
    entries: list[Entry] = [
        ("holiday/", b""),
        ("holiday\\2023\\", b""),
        (info("by-mode", mode=stat.S_IFDIR | 0o755), b""),
        ("holiday/img.jpg", b"photo"),
    ]
    path = build(tmp_path / "a.zip", entries)
    assert reasons(path) == {"holiday/img.jpg": None}


@pytest.mark.parametrize(
    "name",
    [
        "__MACOSX/._img.jpg",
        "__MACOSX/holiday/img.jpg",
        "holiday/._img.jpg",
        "._img.jpg",
        ".DS_Store",
        "holiday/.DS_Store",
        "Thumbs.db",
        "holiday/thumbs.db",
    ],
)
def test_system_clutter_is_skipped_silently(tmp_path: Path, name: str) -> None:
    path = build(tmp_path / "a.zip", [(name, b"\x00\x05\x16\x07 junk"), ("img.jpg", b"photo")])
    assert reasons(path) == {"img.jpg": None}


def test_names_that_only_resemble_clutter_are_kept(tmp_path: Path) -> None:
    names = ["my._img.jpg", "DS_Store.jpg", "MACOSX/img.jpg", "Thumbs.db.jpg", "x__MACOSX/a.jpg"]
    path = build(tmp_path / "a.zip", [(name, b"photo") for name in names])
    assert reasons(path) == dict.fromkeys(names)


# -- skipped with a reason -----------------------------------------------------


@pytest.mark.parametrize(
    "name",
    [
        "/etc/passwd",
        "/holiday/img.jpg",
        "C:\\Windows\\img.jpg",
        "c:/img.jpg",
        "D:img.jpg",
        "\\\\server\\share\\img.jpg",
        "../img.jpg",
        "holiday/../../img.jpg",
        "holiday\\..\\..\\img.jpg",
        "holiday/..",
        "__MACOSX/../../img.jpg",
    ],
)
def test_unsafe_paths_are_reported(tmp_path: Path, name: str) -> None:
    path = build(tmp_path / "a.zip", [(name, b"photo"), ("ok.jpg", b"photo")])
    found = members(path)
    assert [m.reason for m in found] == [UNSAFE_PATH, None]
    assert "unsafe path" in UNSAFE_PATH
    assert found[0].name == name.replace("\\", "/")
    with pytest.raises(ValueError, match="skipped"):
        found[0].open()


@pytest.mark.parametrize("name", ["holiday/..img.jpg", "img..jpg", "..holiday/img.jpg", "ab:c.jpg"])
def test_dots_inside_a_name_are_safe(tmp_path: Path, name: str) -> None:
    path = build(tmp_path / "a.zip", [(name, b"photo")])
    assert reasons(path) == {name: None}


def test_symlinks_and_special_files_are_reported(tmp_path: Path) -> None:
    entries: list[Entry] = [
        (info("link.jpg", mode=stat.S_IFLNK | 0o777), b"/etc/passwd"),
        (info("pipe.jpg", mode=stat.S_IFIFO | 0o644), b"x"),
        (info("plain.jpg", mode=stat.S_IFREG | 0o644), b"photo"),
        (info("no-mode.jpg"), b"photo"),
    ]
    found = reasons(build(tmp_path / "a.zip", entries))
    assert found["link.jpg"] is not None and "symbolic link" in found["link.jpg"]
    assert found["pipe.jpg"] is not None and "not a regular file" in found["pipe.jpg"]
    assert found["plain.jpg"] is None
    assert found["no-mode.jpg"] is None


@pytest.mark.parametrize(
    "name",
    ["inner.zip", "INNER.ZIP", "a.rar", "a.7z", "a.tar", "a.tar.gz", "a.tgz", "a.bz2", "a.xz"],
)
def test_nested_archives_by_name_are_reported(tmp_path: Path, name: str) -> None:
    path = build(tmp_path / "a.zip", [(name, noise(100)), ("ok.jpg", noise(100))])
    assert reasons(path) == {name: NESTED_ARCHIVE, "ok.jpg": None}
    assert NESTED_ARCHIVE == "nested archive; upload it on its own"


def test_nested_zips_by_content_are_reported(tmp_path: Path) -> None:
    inner = build(tmp_path / "inner.zip", [("x.jpg", noise(100))]).read_bytes()
    empty = build(tmp_path / "empty.zip", []).read_bytes()
    entries: list[Entry] = [
        ("renamed.jpg", inner),
        ("empty.jpg", empty),
        ("ok.jpg", b"PKZ" + noise(100)),
    ]
    for compression in (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED):
        path = build(tmp_path / f"outer{compression}.zip", entries, compression=compression)
        assert reasons(path) == {
            "renamed.jpg": NESTED_ARCHIVE,
            "empty.jpg": NESTED_ARCHIVE,
            "ok.jpg": None,
        }


def test_encrypted_members_are_reported(tmp_path: Path) -> None:
    path = build(tmp_path / "a.zip", [("secret.jpg", noise(100)), ("ok.jpg", noise(100))])
    patch(path, "secret.jpg", flag_bits=0x1)
    found = reasons(path)
    assert found["secret.jpg"] is not None and "password" in found["secret.jpg"]
    assert found["ok.jpg"] is None


@pytest.mark.parametrize(("method", "label"), [(9, "Deflate64"), (93, "Zstandard"), (77, "77")])
def test_unsupported_compression_is_reported(tmp_path: Path, method: int, label: str) -> None:
    path = build(tmp_path / "a.zip", [("big.jpg", noise(100)), ("ok.jpg", noise(100))])
    patch(path, "big.jpg", compress_type=method)
    found = reasons(path)
    assert found["big.jpg"] is not None and label in found["big.jpg"]
    assert found["ok.jpg"] is None


def test_members_declared_over_the_size_limit_are_reported(tmp_path: Path) -> None:
    entries = [("at-limit.jpg", noise(4096, 1)), ("over.jpg", noise(4097, 2))]
    path = build(tmp_path / "a.zip", entries, compression=zipfile.ZIP_STORED)
    with open_members(path, max_member_bytes=4096) as found:
        assert found[0].reason is None
        assert read_all(found[0]) == entries[0][1]
    assert found[1].reason is not None
    assert "too large" in found[1].reason and "4 KiB limit" in found[1].reason


def test_zip_bomb_is_reported_by_its_ratio(tmp_path: Path) -> None:
    path = tmp_path / "bomb.zip"
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        with archive.open("bomb.jpg", "w") as stream:
            for _ in range(50):
                stream.write(bytes(2**20))
        archive.writestr("ok.jpg", noise(50_000))
    bomb = zipfile.ZipFile(path).getinfo("bomb.jpg")
    assert bomb.file_size / bomb.compress_size > 900
    assert bomb.file_size < ArchiveLimits().max_member_bytes  # only the ratio catches it
    found = reasons(path)
    assert found["bomb.jpg"] is not None
    assert "zip bomb" in found["bomb.jpg"] and "200:1" in found["bomb.jpg"]
    assert found["ok.jpg"] is None
    # The limit is the one applied: a looser one lets the same member through.
    assert reasons(path, max_ratio=2000.0)["bomb.jpg"] is None


def test_no_compressed_data_for_declared_bytes_is_reported(tmp_path: Path) -> None:
    path = build(tmp_path / "a.zip", [("nothing.jpg", noise(100)), ("ok.jpg", noise(100))])
    patch(path, "nothing.jpg", central_only=True, compress_size=0)
    found = reasons(path)
    assert found["nothing.jpg"] is not None and "zip bomb" in found["nothing.jpg"]
    assert found["ok.jpg"] is None


def test_skipped_members_keep_archive_order_among_good_ones(tmp_path: Path) -> None:
    entries: list[Entry] = [
        ("a.jpg", b"a"),
        ("holiday/", b""),
        ("../b.jpg", b"b"),
        (".DS_Store", b"junk"),
        ("c.zip", noise(10)),
        (info("d.jpg", mode=stat.S_IFLNK | 0o777), b"target"),
        ("e.jpg", b"e"),
    ]
    found = members(build(tmp_path / "a.zip", entries))
    assert [(m.name, m.reason is None) for m in found] == [
        ("a.jpg", True),
        ("../b.jpg", False),
        ("c.zip", False),
        ("d.jpg", False),
        ("e.jpg", True),
    ]


# -- lying headers: the limit holds while reading ------------------------------


def test_member_larger_than_its_header_says_is_cut_off_and_reported(tmp_path: Path) -> None:
    # One MiB of zeros whose directory entry claims 100 000 bytes: the declared
    # size and the ratio (100 000 bytes from ~1 KiB) both pass the checks.
    path = build(tmp_path / "a.zip", [("liar.jpg", bytes(2**20))])
    patch(path, "liar.jpg", file_size=100_000)
    delivered = bytearray()
    with open_members(path, max_member_bytes=200_000) as (member,):
        assert member.reason is None
        with pytest.raises(MemberCorrupt, match="CRC") as caught, member.open() as stream:
            while chunk := stream.read(1000):
                delivered += chunk
    assert isinstance(caught.value, zipfile.BadZipFile)
    assert isinstance(caught.value, ArchiveError)
    assert len(delivered) <= 100_000


def test_small_member_lying_about_its_size_is_reported_while_iterating(tmp_path: Path) -> None:
    # Here the lie is already caught by the peek at the first bytes (zipfile
    # decompresses a whole block, reaches the declared end and checks the CRC).
    path = build(tmp_path / "a.zip", [("liar.jpg", bytes(2**20)), ("ok.jpg", b"photo")])
    patch(path, "liar.jpg", file_size=1000)
    found = reasons(path, max_member_bytes=4096)
    assert found["liar.jpg"] is not None
    assert "damaged" in found["liar.jpg"] and "CRC" in found["liar.jpg"]
    assert found["ok.jpg"] is None


class Overflowing(io.RawIOBase):
    """A decompressor that yields 16 MiB of zeros whatever the member declared, as
    a lying header would if zipfile did not cut streams off at the declared size."""

    def __init__(self, size: int = 16 * 2**20) -> None:
        super().__init__()
        self.left = size
        self.pulled = 0

    def readable(self) -> bool:
        return True

    def readinto(self, buffer: Any) -> int:
        view = memoryview(buffer).cast("B")
        count = min(len(view), self.left)
        view[:count] = bytes(count)
        self.left -= count
        self.pulled += count
        return count


class OverflowingZipFile(zipfile.ZipFile):
    """A ZipFile whose members all decompress through :class:`Overflowing`."""

    streams: list[Overflowing]

    def open(self, name: Any, mode: Any = "r", pwd: Any = None, **kwargs: Any) -> Any:
        stream = Overflowing()
        self.streams.append(stream)
        return stream


def test_reader_stops_at_the_declared_size_whatever_the_decompressor_yields(
    tmp_path: Path,
) -> None:
    path = build(tmp_path / "a.zip", [("liar.jpg", noise(3000))])
    with OverflowingZipFile(path) as archive:
        archive.streams = []
        (member,) = members(archive, max_member_bytes=4096)
        assert member.reason is None
        with pytest.raises(MemberTooLarge, match="declared size"), member.open() as stream:
            stream.read()
        # The overrun was noticed one byte past the declared size, not at the end.
        assert archive.streams[-1].pulled <= 3000 + 1
        delivered = 0
        with pytest.raises(MemberTooLarge), member.open() as stream:
            while chunk := stream.read(512):
                delivered += len(chunk)
        assert delivered <= 3000
        assert archive.streams[-1].pulled <= 3000 + 1


def test_damaged_member_data_fails_the_crc_check(tmp_path: Path) -> None:
    data = noise(5000)
    path = build(tmp_path / "a.zip", [("a.jpg", data)], compression=zipfile.ZIP_STORED)
    raw = bytearray(path.read_bytes())
    raw[raw.index(data) + len(data) - 1] ^= 0xFF
    path.write_bytes(bytes(raw))
    with open_members(path) as (member,):
        assert member.reason is None  # the first bytes look fine
        with pytest.raises(MemberCorrupt, match="CRC") as caught, member.open() as stream:
            stream.read()
    assert isinstance(caught.value, zipfile.BadZipFile)


def bad_signature(raw: bytearray) -> None:
    raw[0:4] = b"XXXX"


def undecodable_name(raw: bytearray) -> None:
    """Local header of the first member: UTF-8 flag on, a name that is not UTF-8."""
    flags = LOCAL.unpack_from(raw, 0)[3]
    struct.pack_into("<H", raw, 6, flags | 0x800)
    raw[LOCAL.size + 1] = 0xFF


@pytest.mark.parametrize("damage", [bad_signature, undecodable_name])
def test_damaged_local_header_is_reported(
    tmp_path: Path, damage: Callable[[bytearray], None]
) -> None:
    path = build(tmp_path / "a.zip", [("a.jpg", b"photo"), ("b.jpg", b"photo")])
    raw = bytearray(path.read_bytes())
    damage(raw)  # the local header of a.jpg, at the start of the file
    path.write_bytes(bytes(raw))
    found = reasons(path)
    assert found["a.jpg"] is not None and "damaged" in found["a.jpg"]
    assert found["b.jpg"] is None


# -- the archive as a whole ----------------------------------------------------


def test_total_declared_size_over_the_limit_fails_before_any_member(tmp_path: Path) -> None:
    entries = [(f"{i}.jpg", noise(1000, i)) for i in range(3)]
    path = build(tmp_path / "a.zip", entries, compression=zipfile.ZIP_STORED)
    iterator = iter_members(path, ArchiveLimits(max_total_bytes=2999))
    with pytest.raises(ArchiveError, match="split it"):
        next(iterator)
    assert len(members(path, max_total_bytes=3000)) == 3


def test_skipped_members_do_not_count_toward_the_total(tmp_path: Path) -> None:
    entries = [
        ("big.jpg", noise(10_000, 1)),
        ("../evil.jpg", noise(10_000, 2)),
        ("a.jpg", noise(2000, 3)),
        ("b.jpg", noise(2000, 4)),
    ]
    path = build(tmp_path / "a.zip", entries, compression=zipfile.ZIP_STORED)
    found = reasons(path, max_member_bytes=5000, max_total_bytes=5000)
    assert [name for name, reason in found.items() if reason is None] == ["a.jpg", "b.jpg"]


def test_too_many_entries_fail_the_archive(tmp_path: Path) -> None:
    entries: list[Entry] = [("holiday/", b"")] + [(f"holiday/{i}.jpg", b"x") for i in range(3)]
    path = build(tmp_path / "a.zip", entries)
    with pytest.raises(ArchiveError, match="4 entries, more than the 3"):
        members(path, max_members=3)
    assert len(members(path, max_members=4)) == 3


@pytest.mark.parametrize(
    "content", [b"", b"\xff\xd8\xff\xe0 a jpeg", b"just text\n" * 100, b"PK\x03\x04 and no more"]
)
def test_not_a_zip_is_an_archive_error(tmp_path: Path, content: bytes) -> None:
    path = tmp_path / "upload.zip"
    path.write_bytes(content)
    with pytest.raises(ArchiveError, match="not a zip archive"):
        members(path)


def central_directory_offset(data: bytes) -> int:
    return END.unpack_from(data, data.rindex(b"PK\x05\x06"))[6]


@pytest.mark.parametrize(
    "cut",
    [
        pytest.param(lambda d: d[:-10], id="end-record-cut"),
        pytest.param(lambda d: d[: len(d) // 2], id="half"),
        pytest.param(
            lambda d: d[: central_directory_offset(d) + 20] + d[d.rindex(b"PK\x05\x06") :],
            id="central-directory-cut",
        ),
    ],
)
def test_truncated_zip_is_an_archive_error(tmp_path: Path, cut: Callable[[bytes], bytes]) -> None:
    entries = [(f"{i}.jpg", noise(3000, i)) for i in range(3)]
    data = build(tmp_path / "a.zip", entries).read_bytes()
    path = tmp_path / "cut.zip"
    path.write_bytes(cut(data))
    with pytest.raises(ArchiveError):
        members(path)


def test_random_damage_raises_only_archive_errors(tmp_path: Path) -> None:
    rng = random.Random(1234)
    entries = [
        ("a/one.jpg", noise(3000, 1)),
        ("two.png", b"x" * 200 + noise(500, 2)),
        ("three.tif", b"abc" * 300),
        ("ünï.jpg", b"hello" * 100),
    ]
    good = bytearray(build(tmp_path / "good.zip", entries).read_bytes())
    path = tmp_path / "damaged.zip"
    outcomes = set()
    for _ in range(300):
        data = bytearray(good)
        for _ in range(rng.randrange(1, 4)):
            data[rng.randrange(len(data))] = rng.randrange(256)
        path.write_bytes(bytes(data))
        try:
            for member in iter_members(path, ArchiveLimits(max_ratio=1e9)):
                if member.reason is None:
                    try:
                        assert len(read_all(member)) <= 3000
                        outcomes.add("read")
                    except ArchiveError:
                        outcomes.add("member error")
                else:
                    outcomes.add("skipped")
        except ArchiveError:
            outcomes.add("archive error")
    assert {"read", "archive error"} <= outcomes


# -- limits --------------------------------------------------------------------


def test_default_limits() -> None:
    limits = ArchiveLimits()
    assert limits.max_members == 20_000
    assert limits.max_member_bytes == 200 * 2**20
    assert limits.max_total_bytes == 20 * 2**30
    assert limits.max_ratio == 200.0


@pytest.mark.parametrize(
    "bad",
    [{"max_members": -1}, {"max_member_bytes": 1.5}, {"max_total_bytes": -1}, {"max_ratio": 0.5}],
)
def test_invalid_limits_are_rejected(bad: dict[str, float]) -> None:
    with pytest.raises(ValueError, match=next(iter(bad))):
        ArchiveLimits(**bad)
