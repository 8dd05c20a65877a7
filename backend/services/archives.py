"""Safe reading of uploaded ``.zip`` archives of photos.

:func:`iter_members` walks an archive's central directory and yields one
:class:`Member` per file, in archive order. A member is either usable
(``reason is None``; :meth:`Member.open` streams its bytes) or skipped with a
``reason`` a person can act on ("nested archive; upload it on its own").
Directories and operating-system clutter (``__MACOSX/``, ``._*``,
``.DS_Store``, ``Thumbs.db``) are left out without a word. Whether a usable
member is an image is the caller's decision; this module only judges archive
safety and never writes a member to disk, so names are for display only.

Problems of the archive as a whole raise :class:`ArchiveError` before the
first member is yielded: not a zip, a damaged central directory, more entries
than ``max_members``, or usable members whose declared sizes add up to more
than ``max_total_bytes``. A caller never has to take back members it has
already stored because the archive turned out unusable.

Sizes in the central directory can lie. :meth:`Member.open` counts the bytes
while they are decompressed and raises :class:`MemberTooLarge` as soon as a
member yields more than it declared, so a reader never produces more than
``max_member_bytes``. A member whose data is damaged (a CRC-32 mismatch, which
:mod:`zipfile` detects when the last byte is read, or a broken compressed
stream) makes the reader raise :class:`MemberCorrupt`, which is both an
:class:`ArchiveError` and a :class:`zipfile.BadZipFile`; the bytes already read
must then be discarded.
"""

from __future__ import annotations

import io
import lzma
import os
import re
import stat
import zipfile
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import IO, BinaryIO

#: Compression methods :mod:`zipfile` can decompress.
SUPPORTED_METHODS = frozenset(
    {zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED, zipfile.ZIP_BZIP2, zipfile.ZIP_LZMA}
)
#: Names of methods that archivers produce but :mod:`zipfile` cannot read.
METHOD_NAMES = {6: "Implode", 9: "Deflate64", 93: "Zstandard", 95: "XZ", 98: "PPMd"}
#: File-name endings of archives; such members are never opened.
ARCHIVE_SUFFIXES = (".zip", ".rar", ".7z", ".tar", ".gz", ".tgz", ".bz2", ".xz")
#: First bytes of a zip: a local file header, or the end record of an empty zip.
ZIP_MAGIC = (b"PK\x03\x04", b"PK\x05\x06")
#: Bytes read at a time when streaming a member.
CHUNK_SIZE = 1024 * 1024

UNSAFE_PATH = "unsafe path in archive (absolute or '..'); skipped"
NESTED_ARCHIVE = "nested archive; upload it on its own"

#: Errors zipfile and the decompressors raise for a damaged member.
_MEMBER_ERRORS = (
    zipfile.BadZipFile,
    EOFError,
    NotImplementedError,
    zlib.error,
    lzma.LZMAError,
    OSError,  # bz2 reports a broken stream as OSError
    ValueError,  # a bad offset (negative seek), a name that is not UTF-8
)
#: Errors zipfile raises while reading a damaged or foreign central directory.
_ARCHIVE_ERRORS = (zipfile.BadZipFile, EOFError, NotImplementedError, ValueError)
_DRIVE = re.compile(r"[A-Za-z]:")


@dataclass(frozen=True, slots=True)
class ArchiveLimits:
    """Bounds on the work and disk space one archive may cost."""

    #: Entries examined (directories included); more raise :class:`ArchiveError`.
    max_members: int = 20_000
    #: Uncompressed size of one member; larger members are skipped.
    max_member_bytes: int = 200 * 2**20
    #: Sum of the declared uncompressed sizes of the usable members.
    max_total_bytes: int = 20 * 2**30
    #: Uncompressed / compressed size of one member; higher looks like a zip bomb.
    max_ratio: float = 200.0

    def __post_init__(self) -> None:
        for name in ("max_members", "max_member_bytes", "max_total_bytes"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 0:
                msg = f"{name} must be an integer >= 0, got {value!r}"
                raise ValueError(msg)
        if not self.max_ratio >= 1:
            msg = f"max_ratio must be >= 1, got {self.max_ratio!r}"
            raise ValueError(msg)


class ArchiveError(ValueError):
    """The archive as a whole is unusable (not a zip, corrupt directory, too many members)."""


class MemberTooLarge(ArchiveError):
    """A member decompressed to more bytes than it declared (or than the limit allows)."""


class MemberCorrupt(ArchiveError, zipfile.BadZipFile):
    """A member's data is damaged: bad CRC-32, broken compressed stream, bad local header."""


@dataclass(frozen=True, slots=True)
class Member:
    """One file of an archive: usable (``reason is None``) or skipped, and why.

    ``name`` is the member's path inside the archive with backslashes turned into
    slashes and unprintable characters replaced, for showing to a person; it is
    not a safe file-system path.
    """

    name: str
    reason: str | None
    _archive: zipfile.ZipFile | None = field(default=None, repr=False, compare=False)
    _info: zipfile.ZipInfo | None = field(default=None, repr=False, compare=False)
    _max_bytes: int = field(default=0, repr=False, compare=False)

    def open(self) -> BinaryIO:
        """Stream the member's decompressed bytes.

        Only for usable members, while their archive is open (when
        :func:`iter_members` opened the archive from a path, that is while the
        iteration runs; streams opened by then stay readable). Reading raises
        :class:`MemberTooLarge` once the member yields more than its declared
        size, and :class:`MemberCorrupt` (also a :class:`zipfile.BadZipFile`)
        when its data is damaged, which for a CRC-32 mismatch is only known
        when the end is reached.
        """
        if self.reason is not None:
            msg = f"{self.name!r} was skipped ({self.reason}); it cannot be opened"
            raise ValueError(msg)
        if self._archive is None or self._info is None:
            msg = f"{self.name!r} does not come from iter_members(); nothing to open"
            raise ValueError(msg)
        if self._archive.fp is None:
            msg = (
                f"the archive of {self.name!r} is closed: open members while iterating, "
                "or pass iter_members() a ZipFile you keep open"
            )
            raise ValueError(msg)
        try:
            raw = self._archive.open(self._info)
        except _MEMBER_ERRORS as exc:
            msg = f"{self.name!r} is damaged in the archive: {exc}"
            raise MemberCorrupt(msg) from exc
        declared = self._info.file_size
        reader = _LimitedReader(raw, name=self.name, declared=declared, max_bytes=self._max_bytes)
        return io.BufferedReader(reader, buffer_size=CHUNK_SIZE)


def is_zip(head: bytes) -> bool:
    """Whether ``head``, the first bytes of a file, start like a zip archive.

    True for a local file header (``PK\\x03\\x04``) and for an empty archive
    (``PK\\x05\\x06``). Self-extracting archives, which start with a program,
    are not recognised.
    """
    return bytes(head[:4]) in ZIP_MAGIC


def iter_members(
    archive: zipfile.ZipFile | str | os.PathLike[str] | IO[bytes],
    limits: ArchiveLimits = ArchiveLimits(),
) -> Iterator[Member]:
    """Yield the archive's files as :class:`Member` s, in archive order.

    Parameters
    ----------
    archive : zipfile.ZipFile, path or binary file object
        An open ``ZipFile`` stays open and owned by the caller. A path or file
        object is opened here and closed when the iteration ends; open the
        usable members during the iteration.
    limits : ArchiveLimits
        The bounds to enforce.

    Yields
    ------
    Member
        Every file that is not a directory or system clutter. Skipped ones
        carry a ``reason``: unsafe path (absolute or with a ``..`` part),
        symbolic link or other special file, password protection, an
        unsupported compression method, a nested archive (by name ending or
        by zip magic in its first bytes), a declared size over
        ``max_member_bytes``, a compression ratio over ``max_ratio``, or a
        damaged local header.

    Raises
    ------
    ArchiveError
        Before anything is yielded, when the file is not a readable zip, has
        more than ``max_members`` entries, or its usable members declare more
        than ``max_total_bytes`` in total.
    """
    if isinstance(archive, zipfile.ZipFile):
        yield from _iter_open(archive, limits)
        return
    try:
        opened = zipfile.ZipFile(archive)
    except _ARCHIVE_ERRORS as exc:
        msg = f"not a zip archive, or a damaged one ({exc}); re-create it and upload it again"
        raise ArchiveError(msg) from exc
    with opened:
        yield from _iter_open(opened, limits)


def _iter_open(archive: zipfile.ZipFile, limits: ArchiveLimits) -> Iterator[Member]:
    infos = archive.infolist()
    if len(infos) > limits.max_members:
        msg = (
            f"the archive has {len(infos)} entries, more than the {limits.max_members} "
            "allowed; split it into smaller archives"
        )
        raise ArchiveError(msg)

    # Judge every entry from the central directory first, so that an archive
    # too large in total fails before its first member is handed out.
    planned: list[tuple[zipfile.ZipInfo, str, str | None]] = []
    total = 0
    for info in infos:
        path = info.filename.replace("\\", "/")
        if _is_directory(info, path):
            continue
        unsafe = _is_unsafe(path)
        if not unsafe and _is_clutter(path):
            continue
        reason = UNSAFE_PATH if unsafe else _static_reason(info, path, limits)
        if reason is None:
            total += info.file_size
        planned.append((info, _display_name(path), reason))
    if total > limits.max_total_bytes:
        msg = (
            f"the archive unpacks to {_bytes(total)}, more than the "
            f"{_bytes(limits.max_total_bytes)} allowed; split it into smaller archives"
        )
        raise ArchiveError(msg)

    for info, name, reason in planned:
        if reason is None:
            reason = _content_reason(archive, info)
        if reason is None:
            yield Member(
                name, None, _archive=archive, _info=info, _max_bytes=limits.max_member_bytes
            )
        else:
            yield Member(name, reason)


def _is_directory(info: zipfile.ZipInfo, path: str) -> bool:
    mode = info.external_attr >> 16
    return path.endswith("/") or (stat.S_ISDIR(mode) and info.file_size == 0)


def _is_unsafe(path: str) -> bool:
    """Absolute (``/x``, ``//server``, ``C:\\x``, ``C:x``) or with a ``..`` part."""
    if path.startswith("/") or _DRIVE.match(path):
        return True
    return ".." in path.split("/")


def _is_clutter(path: str) -> bool:
    """Files that macOS and Windows add to archives behind the user's back."""
    parts = path.split("/")
    base = parts[-1].casefold()
    return (
        "__macosx" in (part.casefold() for part in parts)
        or base.startswith("._")
        or base in {".ds_store", "thumbs.db"}
    )


def _static_reason(info: zipfile.ZipInfo, path: str, limits: ArchiveLimits) -> str | None:
    """Why a member must be skipped, judged from its directory entry alone."""
    kind = stat.S_IFMT(info.external_attr >> 16)
    if kind == stat.S_IFLNK:
        return "symbolic link, not a file; skipped"
    if kind not in (0, stat.S_IFREG):
        return "not a regular file (device, pipe or directory with data); skipped"
    if info.flag_bits & 0x1:
        return "password-protected; re-create the zip without a password"
    if info.compress_type not in SUPPORTED_METHODS:
        method = METHOD_NAMES.get(info.compress_type, f"method {info.compress_type}")
        return (
            f"compressed with {method}, which is not supported; "
            "re-create the zip with standard (Deflate) compression"
        )
    if path.rsplit("/", 1)[-1].casefold().endswith(ARCHIVE_SUFFIXES):
        return NESTED_ARCHIVE
    if info.file_size > limits.max_member_bytes:
        return (
            f"file too large: {_bytes(info.file_size)} uncompressed, over the "
            f"{_bytes(limits.max_member_bytes)} limit per file; skipped"
        )
    if info.file_size > 0:
        if info.compress_size <= 0:
            return (
                f"declares {_bytes(info.file_size)} from no compressed data, over the "
                f"{limits.max_ratio:g}:1 compression limit (possible zip bomb); skipped"
            )
        ratio = info.file_size / info.compress_size
        if ratio > limits.max_ratio:
            return (
                f"compresses {ratio:.0f}:1, over the {limits.max_ratio:g}:1 compression "
                "limit (possible zip bomb); skipped"
            )
    return None


def _content_reason(archive: zipfile.ZipFile, info: zipfile.ZipInfo) -> str | None:
    """Why a member must be skipped, judged from its first bytes."""
    try:
        with archive.open(info) as stream:
            head = stream.read(len(ZIP_MAGIC[0]))
    except _MEMBER_ERRORS as exc:
        return f"damaged in the archive ({exc}); re-create the zip and upload it again"
    return NESTED_ARCHIVE if is_zip(head) else None


def _display_name(path: str) -> str:
    return "".join(char if char.isprintable() else "\ufffd" for char in path)


def _bytes(count: int) -> str:
    """``count`` bytes for people: '512 bytes', '4 KiB', '1.5 GiB'."""
    if count < 1024:
        return f"{count} bytes"
    value = float(count)
    for unit in ("KiB", "MiB", "GiB", "TiB"):
        value /= 1024
        if value < 1024 or unit == "TiB":
            break
    return f"{value:.1f}".removesuffix(".0") + f" {unit}"


class _LimitedReader(io.RawIOBase):
    """A member's stream that stops at its declared size (and the size limit)."""

    def __init__(self, raw: IO[bytes], *, name: str, declared: int, max_bytes: int) -> None:
        super().__init__()
        self._raw = raw
        self._name = name
        self._declared = declared
        self._max_bytes = max_bytes
        self._cap = min(declared, max_bytes)
        self._count = 0

    def readable(self) -> bool:
        return True

    def readinto(self, buffer: bytearray | memoryview) -> int:  # type: ignore[override]
        view = memoryview(buffer).cast("B")
        # One byte past the cap is asked for, so that an overrun is noticed.
        wanted = min(len(view), self._cap - self._count + 1)
        try:
            data = self._raw.read(wanted)
        except _MEMBER_ERRORS as exc:
            msg = f"{self._name!r} is damaged in the archive: {exc}"
            raise MemberCorrupt(msg) from exc
        if self._count + len(data) > self._cap:
            if self._declared <= self._max_bytes:
                limit = f"its declared size of {_bytes(self._declared)}"
            else:
                limit = f"the {_bytes(self._max_bytes)} limit per file"
            msg = f"{self._name!r} decompresses to more than {limit}"
            raise MemberTooLarge(msg)
        view[: len(data)] = data
        self._count += len(data)
        return len(data)

    def close(self) -> None:
        if not self.closed:
            self._raw.close()
        super().close()
