"""Storage in a local (or shared network) folder.

Layout under ``root``: ``ab/cdef...<suffix>`` for objects and ``.tmp/`` for
writes in progress. A write goes to a temporary file in ``.tmp/`` (same
filesystem), is flushed and fsynced, then moved into place with
:func:`os.replace`, so readers never see a partial object; a failed write
removes its temporary file.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import os
import tempfile
from pathlib import Path
from typing import BinaryIO

from backend.storage.base import (
    CHUNK_SIZE,
    CorruptObject,
    InvalidKey,
    ObjectTooLarge,
    check_key,
    check_suffix,
    digest_of,
    key_for,
    unwritable,
)

TMP_DIR = ".tmp"


class LocalStorage:
    """Content-addressed objects in the folder ``root`` (created on first write)."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root).resolve()

    def __repr__(self) -> str:
        return f"LocalStorage({str(self.root)!r})"

    # -- writing -------------------------------------------------------------

    def put_bytes(self, data: bytes, *, suffix: str = "") -> str:
        return self.put_stream(io.BytesIO(data), suffix=suffix)

    def put_file(self, path: str | Path, *, suffix: str = "") -> str:
        with open(path, "rb") as source:
            return self.put_stream(source, suffix=suffix)

    def put_stream(
        self, stream: BinaryIO, *, suffix: str = "", max_bytes: int | None = None
    ) -> str:
        check_suffix(suffix)
        if max_bytes is not None and max_bytes < 0:
            msg = f"max_bytes must be >= 0, got {max_bytes}"
            raise ValueError(msg)
        try:
            return self._put(stream, suffix, max_bytes)
        except OSError as exc:
            if (translated := unwritable(exc)) is not None:
                raise translated from exc
            raise

    def _put(self, stream: BinaryIO, suffix: str, max_bytes: int | None) -> str:
        tmp_dir = self.root / TMP_DIR
        tmp_dir.mkdir(parents=True, exist_ok=True)
        handle, tmp_name = tempfile.mkstemp(dir=tmp_dir, prefix="put-")
        tmp_path = Path(tmp_name)
        try:
            digest = hashlib.sha256()
            written = 0
            with os.fdopen(handle, "wb") as out:
                while chunk := stream.read(CHUNK_SIZE):
                    written += len(chunk)
                    if max_bytes is not None and written > max_bytes:
                        msg = f"object larger than the {max_bytes} bytes allowed"
                        raise ObjectTooLarge(msg)
                    digest.update(chunk)
                    out.write(chunk)
                out.flush()
                os.fsync(out.fileno())
            key = key_for(digest.hexdigest(), suffix)
            target = self._resolve(key)
            if target.exists():
                tmp_path.unlink()  # same content already stored
                return key
            target.parent.mkdir(exist_ok=True)
            tmp_path.chmod(0o644)
            os.replace(tmp_path, target)
            _fsync_dir(target.parent)
            return key
        except BaseException:
            tmp_path.unlink(missing_ok=True)
            raise

    # -- reading -------------------------------------------------------------

    def open(self, key: str) -> BinaryIO:
        return open(self._resolve(key), "rb")  # noqa: SIM115 - the caller closes it

    def path(self, key: str) -> Path:
        target = self._resolve(key)
        if not target.is_file():
            msg = f"no object with key {key!r}"
            raise FileNotFoundError(msg)
        return target

    def verified_path(self, key: str) -> Path:
        target = self.path(key)
        digest = hashlib.sha256()
        with open(target, "rb") as handle:
            while chunk := handle.read(CHUNK_SIZE):
                digest.update(chunk)
        _check_digest(key, digest.hexdigest())
        return target

    def read_bytes(self, key: str) -> bytes:
        data = self.path(key).read_bytes()
        _check_digest(key, hashlib.sha256(data).hexdigest())
        return data

    def exists(self, key: str) -> bool:
        return self._resolve(key).is_file()

    def size(self, key: str) -> int:
        return self._resolve(key).stat().st_size

    def delete(self, key: str) -> None:
        self._resolve(key).unlink(missing_ok=True)

    # -- keys ----------------------------------------------------------------

    def _resolve(self, key: str) -> Path:
        """The path of a well-formed key, which always lies inside ``root``."""
        check_key(key)
        target = (self.root / key).resolve()
        if not target.is_relative_to(self.root):  # defence in depth (symlinked folders)
            msg = f"storage key {key!r} resolves outside the storage root"
            raise InvalidKey(msg)
        return target


def _check_digest(key: str, actual: str) -> None:
    if actual != digest_of(key):
        msg = (f"stored object {key} is damaged (its bytes hash to {actual[:12]}...): "
               "restore it from a backup, or run `photocollage check`")
        raise CorruptObject(msg)


def _fsync_dir(directory: Path) -> None:
    """Make a rename durable (POSIX); a no-op where folders cannot be opened."""
    with contextlib.suppress(OSError):
        fd = os.open(directory, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
