"""Adding photos to a library: single images and .zip archives, each file answered
accepted / duplicate / rejected with the reason, the good ones kept.

Bytes are streamed into content-addressed storage (never the whole upload in
memory); photo rows are added in the caller's transaction, so an upload that
fails half-way leaves no row pointing at nothing, and objects that no row
refers to are removed again.

Quotas hold under concurrency: every file is first stored and checked without
touching the database's write side; then the quota space is locked
(:func:`backend.services.quotas.lock_space`), usage, the library's size and
duplicates are counted again under the lock, and the files that fit are added, in
order. Concurrent uploads to one space wait for each other only in that last step.
"""

from __future__ import annotations

import os
import re
import tempfile
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import PurePosixPath
from typing import BinaryIO, Literal

import sqlalchemy as sa
from sqlalchemy.orm import Session

from backend.db.models import KEY_COLUMNS, Library, Photo, Team, new_id
from backend.services import archives, audit, quotas, teams
from backend.services.errors import InvalidInput
from backend.services.images import inspect_image
from backend.settings import Settings
from backend.storage import ObjectTooLarge, Storage, StorageUnavailable
from backend.storage.base import digest_of, unwritable

Status = Literal["accepted", "duplicate", "rejected"]
_EXT = re.compile(r"\.[a-z0-9]{1,8}$")
_DUPLICATE = "the library already has this photo"
#: sha256 values per query when looking for duplicates (SQLite allows 32,766 parameters).
_CHUNK = 500


@dataclass(frozen=True, slots=True)
class FileResult:
    """What became of one uploaded file (or one member of an uploaded archive)."""

    name: str
    status: Status
    reason: str | None = None
    image_id: str | None = None


def client_file_name(name: str | None, default: str = "unnamed") -> str:
    """A file name as a client sent it, made fit to store and show: its last path part
    (backslashes taken for slashes), unprintable characters (NUL, controls) replaced by
    U+FFFD, at most 255 characters (the end kept, for the extension)."""
    base = PurePosixPath((name or "").replace("\\", "/")).name
    return "".join(char if char.isprintable() else "\ufffd" for char in base)[-255:] or default


def _suffix(name: str) -> str:
    match = _EXT.search(name.lower())
    return match.group(0) if match else ""


def referenced(session: Session, key: str) -> bool:
    """Whether any row still refers to storage object ``key`` (one query over every
    column that holds a key: a collage keeps its target's file after the target goes)."""
    return bool(session.scalar(sa.select(sa.or_(
        *(sa.exists().where(column == key) for column in KEY_COLUMNS)))))


def discard_unreferenced(session: Session, storage: Storage, keys: Iterable[str]) -> None:
    for key in set(keys):
        if not referenced(session, key):
            storage.delete(key)


@dataclass(frozen=True, slots=True)
class _Candidate:
    """A stored, decodable file not known to the library when checked: added if it fits."""

    index: int  # its place in the results
    name: str
    key: str
    sha256: str
    size: int


@dataclass(slots=True)
class _Room:
    """What the quota space and the library still hold, counted under the lock."""

    quota: teams.Quota
    space: str  # "the team's" or "your"
    used_bytes: int
    used_photos: int
    library_photos: int
    library_limit: int

    def refusal(self, size: int) -> str | None:
        """Why a photo of ``size`` bytes does not fit (None: it does)."""
        if self.library_photos >= self.library_limit:
            return f"the library is full ({self.library_limit:,} photos)"
        if self.used_photos + 1 > self.quota.max_photos:
            return f"{self.space} photo quota of {self.quota.max_photos:,} photos is used up"
        if self.used_bytes + size > self.quota.max_storage_bytes:
            return (f"{self.space} storage quota of {self.quota.max_storage_bytes:,} bytes "
                    "would be exceeded")
        return None

    def take(self, size: int) -> None:
        self.used_bytes += size
        self.used_photos += 1
        self.library_photos += 1


class _Batch:
    """One upload request adding photos to one library."""

    def __init__(self, session: Session, storage: Storage, settings: Settings,
                 library: Library) -> None:
        self.session, self.storage, self.settings, self.library = (
            session, storage, settings, library)
        self.results: list[FileResult | None] = []  # None: decided in add_rows
        self.candidates: list[_Candidate] = []
        self.repeats: list[tuple[int, str, int]] = []  # (index, name, index of first copy)
        self.new_keys: list[str] = []
        self.seen: dict[str, int] = {}  # sha256 -> index of its first copy in this batch

    def reject(self, name: str, reason: str) -> None:
        self.results.append(FileResult(name, "rejected", reason))

    def add_image(self, name: str, stream: BinaryIO) -> None:
        """Store and check one file; a new one becomes a candidate (no row yet)."""
        name = name[-255:]
        try:
            key = self.storage.put_stream(stream, suffix=_suffix(name),
                                          max_bytes=self.settings.max_image_bytes)
        except ObjectTooLarge:
            self.reject(name, f"larger than the limit of {self.settings.max_image_bytes:,} bytes")
            return
        except StorageUnavailable as exc:  # disk full or read-only: this file only
            self.reject(name, str(exc))
            return
        except archives.ArchiveError as exc:
            self.reject(name, str(exc))
            return
        self.new_keys.append(key)
        try:
            inspect_image(self.storage.path(key), max_pixels=self.settings.max_pixels)
        except InvalidInput as exc:
            self.reject(name, exc.message)
            return
        sha = digest_of(key)
        if sha in self.seen:
            self.repeats.append((len(self.results), name, self.seen[sha]))
        else:
            self.seen[sha] = len(self.results)
            self.candidates.append(_Candidate(len(self.results), name, key, sha,
                                              self.storage.size(key)))
        self.results.append(None)

    def _room(self) -> _Room:
        """Usage and quotas as they are now (call under the lock: read afresh)."""
        team = (self.session.get(Team, self.library.team_id, populate_existing=True)
                if self.library.team_id else None)
        used_bytes, used_photos = teams.usage(self.session, self.library)
        count = self.session.scalar(
            sa.select(sa.func.count()).where(Photo.library_id == self.library.id)) or 0
        return _Room(teams.quota(self.settings, team), "the team's" if team else "your",
                     used_bytes, used_photos, count, self.settings.max_images_per_library)

    def add_rows(self) -> None:
        """Under the quota space's lock: add the candidates that are new and fit, in order;
        then answer the repeats within the batch as their first copy was answered."""
        if self.candidates:
            quotas.lock_space(self.session, self.library)
            room = self._room()
            existing = _existing(self.session, self.library.id,
                                 [c.sha256 for c in self.candidates])
            for c in self.candidates:
                self.results[c.index] = self._decide(c, room, existing.get(c.sha256))
            self.session.flush()
        for index, name, first in self.repeats:
            answer = self.results[first]
            assert answer is not None
            self.results[index] = (FileResult(name, "rejected", answer.reason)
                                   if answer.status == "rejected"
                                   else FileResult(name, "duplicate", _DUPLICATE,
                                                   answer.image_id))

    def _decide(self, c: _Candidate, room: _Room, existing: str | None) -> FileResult:
        """A duplicate, a refusal, or the photo row added (taking its room)."""
        if existing is not None:
            return FileResult(c.name, "duplicate", _DUPLICATE, existing)
        reason = room.refusal(c.size)
        if reason is not None:
            return FileResult(c.name, "rejected", reason)
        room.take(c.size)
        photo_id = new_id()
        self.session.add(Photo(id=photo_id, library_id=self.library.id, sha256=c.sha256,
                               original_key=c.key, original_name=c.name, size_bytes=c.size))
        return FileResult(c.name, "accepted", None, photo_id)

    def add_archive(self, name: str, stream: BinaryIO) -> None:
        tmp_dir = self.settings.data_dir / "tmp"
        try:
            tmp_dir.mkdir(parents=True, exist_ok=True)
            handle, tmp_name = tempfile.mkstemp(dir=tmp_dir, prefix="upload-", suffix=".zip")
        except OSError as exc:
            self._reject_unwritable(name, exc)
            return
        try:
            try:
                with os.fdopen(handle, "wb") as out:
                    copied = _copy_limited(stream, out, self.settings.max_upload_bytes)
            except OSError as exc:
                self._reject_unwritable(name, exc)
                return
            if copied is None:
                self.reject(name, f"larger than the upload limit of "
                            f"{self.settings.max_upload_bytes:,} bytes")
                return
            try:
                for member in archives.iter_members(tmp_name, self._archive_limits()):
                    shown = f"{name}/{member.name}"
                    if member.reason is not None:
                        self.reject(shown, member.reason)
                        continue
                    try:
                        with member.open() as data:
                            self.add_image(shown, data)
                    except (archives.ArchiveError, OSError, EOFError) as exc:
                        # CRC errors, truncated data: this member only
                        self.reject(shown, f"unreadable in the archive: {exc}")
            except archives.ArchiveError as exc:
                self.reject(name, str(exc))
        finally:
            os.unlink(tmp_name)

    def _reject_unwritable(self, name: str, exc: OSError) -> None:
        translated = unwritable(exc)
        if translated is None:
            raise exc
        self.reject(name, str(translated))

    def _archive_limits(self) -> archives.ArchiveLimits:
        return archives.ArchiveLimits(max_member_bytes=self.settings.max_image_bytes,
                                      max_total_bytes=self.settings.max_upload_bytes * 50)


def _copy_limited(source: BinaryIO, out: BinaryIO, limit: int) -> int | None:
    """Copy in 1 MiB chunks; None (having stopped) if more than ``limit`` bytes come."""
    total = 0
    while chunk := source.read(1024 * 1024):
        total += len(chunk)
        if total > limit:
            return None
        out.write(chunk)
    return total


def _existing(session: Session, library_id: str, shas: list[str]) -> dict[str, str]:
    """sha256 -> photo id of those of ``shas`` that ``library_id`` already has."""
    found: dict[str, str] = {}
    for start in range(0, len(shas), _CHUNK):
        rows = session.execute(sa.select(Photo.sha256, Photo.id).where(
            Photo.library_id == library_id, Photo.sha256.in_(shas[start:start + _CHUNK])))
        found.update((sha, photo_id) for sha, photo_id in rows)
    return found


def _is_archive(name: str, head: bytes) -> bool:
    return archives.is_zip(head) or PurePosixPath(name.lower()).suffix == ".zip"


def add_uploads(session: Session, storage: Storage, settings: Settings, library: Library,
                files: Iterable[tuple[str, BinaryIO]], *, user_id: str | None = None
                ) -> list[FileResult]:
    """Add each ``(filename, stream)``: an image, or a .zip of images.

    Rows are added to ``session`` (the caller commits, then queues indexing);
    objects of rejected files are removed unless some row refers to them.
    """
    batch = _Batch(session, storage, settings, library)
    for name, stream in files:
        name = client_file_name(name)
        head = _peek(stream)
        if _is_archive(name, head):
            batch.add_archive(name, stream)
        else:
            batch.add_image(name, stream)
    batch.add_rows()
    results = [r for r in batch.results if r is not None]
    # counted, not carried: concurrent uploads to one library must not undercount
    library.photo_count = session.scalar(
        sa.select(sa.func.count()).where(Photo.library_id == library.id)) or 0
    accepted = [r for r in results if r.status == "accepted"]
    if accepted:
        audit.record(session, library.team_id, user_id, "photos.uploaded", "library",
                     library.id, {"accepted": len(accepted),
                                  "names": [r.name for r in accepted[:20]]})
    session.flush()
    # objects of rejected files: no row refers to them (unless another library has them)
    discard_unreferenced(session, storage, batch.new_keys)
    return results


def _peek(stream: BinaryIO) -> bytes:
    head = stream.read(8)
    stream.seek(0)
    return head
