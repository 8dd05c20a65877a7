"""The storage interface shared by the API and the workers.

Objects are immutable and content-addressed: a key is derived from the SHA-256
of the bytes (``ab/cdef...<suffix>``), so storing equal bytes twice yields the
same key and one copy. Callers treat keys as opaque strings and keep them in
the database; they never build paths from them.
"""

from __future__ import annotations

import errno
import re
from pathlib import Path
from typing import BinaryIO, Protocol, runtime_checkable

#: ``""`` or up to three dot-parts of lowercase letters/digits: ".jpg", ".json", ".tar.gz".
SUFFIX = re.compile(r"(?:\.[a-z0-9]{1,16}){0,3}")
#: Two hex digits, a slash, the other 62 hex digits of the SHA-256, then the suffix.
KEY = re.compile(r"[0-9a-f]{2}/[0-9a-f]{62}(?:\.[a-z0-9]{1,16}){0,3}")

#: Bytes read and hashed at a time when streaming.
CHUNK_SIZE = 1024 * 1024


class InvalidKey(ValueError):
    """A key or suffix that this storage never produces (e.g. a path-traversal attempt)."""


class ObjectTooLarge(ValueError):
    """A stream longer than the ``max_bytes`` allowed; nothing was stored."""


class StorageUnavailable(Exception):
    """The storage is full or not writable (ENOSPC, EDQUOT, EROFS, EACCES); nothing
    was stored. The message says which, for the person whose upload or job failed."""


class CorruptObject(Exception):
    """An object whose bytes no longer hash to its key (bit rot, a hand-edited file)."""


#: ``errno`` values that mean "the storage cannot take writes", not "this input is bad".
UNWRITABLE = {errno.ENOSPC: "full", errno.EDQUOT: "over its disk quota",
              errno.EROFS: "read-only", errno.EACCES: "not writable",
              errno.EPERM: "not writable"}


def unwritable(exc: OSError) -> StorageUnavailable | None:
    """The :class:`StorageUnavailable` an ``OSError`` from a write means, if any."""
    what = UNWRITABLE.get(exc.errno or 0)
    if what is None:
        return None
    return StorageUnavailable(f"the server's storage is {what} ({exc.strerror}); nothing "
                              "was stored: try again later or tell the administrator")


def key_for(digest: str, suffix: str) -> str:
    """The key of content with hex SHA-256 ``digest``, stored with ``suffix``."""
    check_suffix(suffix)
    return f"{digest[:2]}/{digest[2:]}{suffix}"


def check_suffix(suffix: str) -> None:
    if not SUFFIX.fullmatch(suffix):
        msg = f"invalid suffix {suffix!r}: expected '' or lowercase dot-parts like '.jpg'"
        raise InvalidKey(msg)


def check_key(key: str) -> None:
    if not isinstance(key, str) or not KEY.fullmatch(key):
        msg = f"invalid storage key {key!r}"
        raise InvalidKey(msg)


def digest_of(key: str) -> str:
    """The hex SHA-256 a valid key was derived from."""
    check_key(key)
    return key[:2] + key[3:65]


@runtime_checkable
class Storage(Protocol):
    """Immutable, content-addressed blobs. Writes are atomic: an object is either
    complete under its key or absent. Missing keys raise :class:`FileNotFoundError`,
    malformed keys :class:`InvalidKey`."""

    def put_bytes(self, data: bytes, *, suffix: str = "") -> str:
        """Store ``data``; return its key."""
        ...

    def put_stream(
        self, stream: BinaryIO, *, suffix: str = "", max_bytes: int | None = None
    ) -> str:
        """Store what ``stream`` yields until EOF, hashing while copying, in bounded
        memory; raise :class:`ObjectTooLarge` (storing nothing) past ``max_bytes``."""
        ...

    def put_file(self, path: str | Path, *, suffix: str = "") -> str:
        """Store a copy of the file at ``path`` (streamed); return its key."""
        ...

    def open(self, key: str) -> BinaryIO:
        """The object's bytes as a binary file object opened for reading."""
        ...

    def path(self, key: str) -> Path:
        """A local filesystem path holding the object (to pass to the engine).
        Read it, never write it. A remote backend would return a cached copy."""
        ...

    def verified_path(self, key: str) -> Path:
        """:meth:`path`, after checking that the bytes still hash to ``key``;
        :class:`CorruptObject` if not."""
        ...

    def read_bytes(self, key: str) -> bytes:
        """The whole object, its hash checked (:class:`CorruptObject`)."""
        ...

    def exists(self, key: str) -> bool: ...

    def delete(self, key: str) -> None:
        """Remove the object; no error if it is already gone. Equal content shares
        one key, so the caller deletes only keys no database row still refers to."""
        ...

    def size(self, key: str) -> int:
        """The object's length in bytes."""
        ...
