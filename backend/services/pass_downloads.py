"""Every pass of a finished collage in one zip, made as it is sent.

The zip holds, in order, each pass's collage and its error map, then the result:
``pass-1.png``, ``pass-1-error-map.png``, ..., ``result.png``. The members are the
stored PNGs as they are (stored, not deflated: a PNG does not compress again), read in
pieces and written to the answer as they come, so no copy of the archive is kept in
memory or on disk. Only a succeeded collage has one (:class:`Conflict` before).
"""

from __future__ import annotations

import zipfile
from collections.abc import Iterator

from backend.db.models import Collage, CollageState
from backend.services.errors import Conflict, NotFound
from backend.storage import Storage

#: Bytes read from storage at a time.
CHUNK = 1 << 16


def members(job: Collage) -> list[tuple[str, str]]:
    """``(name in the zip, storage key)`` of every file of the archive, in order; refuses
    a collage that has not succeeded."""
    if job.state != CollageState.SUCCEEDED or job.result_key is None:
        raise Conflict(f"the collage is {job.state.value}, not finished: its passes are "
                       "downloaded together once it is", code="not_ready",
                       details={"state": job.state.value})
    files = []
    for row in sorted(job.passes, key=lambda p: p.level):
        files.append((f"pass-{row.level + 1}.png", row.image_key))
        if row.error_map_key is not None:
            files.append((f"pass-{row.level + 1}-error-map.png", row.error_map_key))
    files.append(("result.png", job.result_key))
    return files


def check_stored(storage: Storage, files: list[tuple[str, str]]) -> None:
    """Every member is in storage (before the first byte is sent: a missing one is a
    clean 404, not a broken download)."""
    for name, key in files:
        try:
            storage.path(key)
        except FileNotFoundError:
            raise NotFound(f"{name} of this collage is no longer stored",
                           code="not_found") from None


class _Sink:
    """A write-only, unseekable file: what ``zipfile`` writes piles up until taken."""

    def __init__(self) -> None:
        self.pieces: list[bytes] = []

    def write(self, data: bytes) -> int:
        self.pieces.append(bytes(data))
        return len(data)

    def flush(self) -> None:
        pass

    def take(self) -> bytes:
        data, self.pieces = b"".join(self.pieces), []
        return data


def stream(storage: Storage, files: list[tuple[str, str]]) -> Iterator[bytes]:
    """The zip of ``files`` (see :func:`members`), piece by piece."""
    sink = _Sink()
    with zipfile.ZipFile(sink, "w", compression=zipfile.ZIP_STORED) as archive:  # type: ignore[arg-type]
        for name, key in files:
            with storage.open(key) as source, archive.open(name, "w") as member:
                while chunk := source.read(CHUNK):
                    member.write(chunk)
                    if piece := sink.take():
                        yield piece
    if piece := sink.take():  # the last member's descriptor and the directory
        yield piece
