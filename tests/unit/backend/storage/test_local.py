from __future__ import annotations

import hashlib
import io
import os
import tracemalloc
from pathlib import Path

import pytest

from backend.storage import (
    CorruptObject,
    InvalidKey,
    LocalStorage,
    ObjectTooLarge,
    Storage,
    StorageUnavailable,
)
from backend.storage.base import CHUNK_SIZE, digest_of


@pytest.fixture
def storage(tmp_path: Path) -> LocalStorage:
    return LocalStorage(tmp_path / "blobs")


def visible_files(storage: LocalStorage) -> list[Path]:
    """Everything a reader could find under a key (i.e. outside ``.tmp``)."""
    if not storage.root.exists():
        return []
    return sorted(p for p in storage.root.rglob("*") if p.is_file() and ".tmp" not in p.parts)


def test_is_a_storage(storage: LocalStorage) -> None:
    assert isinstance(storage, Storage)


def test_put_bytes_is_content_addressed(storage: LocalStorage) -> None:
    data = b"hello photocollage"
    digest = hashlib.sha256(data).hexdigest()
    key = storage.put_bytes(data, suffix=".txt")
    assert key == f"{digest[:2]}/{digest[2:]}.txt"
    assert digest_of(key) == digest
    assert storage.exists(key)
    assert storage.size(key) == len(data)
    with storage.open(key) as stored:
        assert stored.read() == data
    assert storage.path(key).read_bytes() == data
    assert storage.path(key).is_relative_to(storage.root)


def test_equal_content_is_stored_once(storage: LocalStorage, tmp_path: Path) -> None:
    source = tmp_path / "photo.jpg"
    source.write_bytes(b"\xff\xd8 jpeg-ish bytes")
    first = storage.put_bytes(source.read_bytes(), suffix=".jpg")
    second = storage.put_file(source, suffix=".jpg")
    third = storage.put_stream(io.BytesIO(source.read_bytes()), suffix=".jpg")
    assert first == second == third
    assert len(visible_files(storage)) == 1
    assert list((storage.root / ".tmp").iterdir()) == []
    assert storage.put_bytes(b"other") != first


def test_suffix_is_part_of_the_key(storage: LocalStorage) -> None:
    assert storage.put_bytes(b"x", suffix=".png") != storage.put_bytes(b"x", suffix="")
    assert storage.put_bytes(b"x", suffix=".tar.gz").endswith(".tar.gz")


@pytest.mark.parametrize("suffix", ["jpg", ".JPG", "/../x", ".a/b", ". ", "." + "a" * 17])
def test_bad_suffixes_are_refused(storage: LocalStorage, suffix: str) -> None:
    with pytest.raises(InvalidKey, match="suffix"):
        storage.put_bytes(b"x", suffix=suffix)
    assert visible_files(storage) == []


def test_empty_object(storage: LocalStorage) -> None:
    key = storage.put_bytes(b"")
    assert digest_of(key) == hashlib.sha256(b"").hexdigest()
    assert storage.size(key) == 0


def test_delete_is_idempotent(storage: LocalStorage) -> None:
    key = storage.put_bytes(b"to delete")
    storage.delete(key)
    assert not storage.exists(key)
    storage.delete(key)
    with pytest.raises(FileNotFoundError):
        storage.open(key)
    with pytest.raises(FileNotFoundError):
        storage.path(key)
    with pytest.raises(FileNotFoundError):
        storage.size(key)


VALID = "ab/" + "c" * 62


@pytest.mark.parametrize(
    "key",
    [
        "../etc/passwd",
        "ab/../../etc/passwd",
        "/etc/passwd",
        "ab/" + "c" * 61 + "/",
        VALID + "/../x",
        "ab\\" + "c" * 62,
        "AB/" + "C" * 62,
        "ab/" + "c" * 61,
        VALID + ".",
        "",
        ".tmp/put-123",
        VALID + "\x00",
    ],
)
def test_malformed_and_traversal_keys_are_refused(storage: LocalStorage, key: str) -> None:
    for action in (storage.open, storage.path, storage.exists, storage.size, storage.delete):
        with pytest.raises(InvalidKey):
            action(key)


def test_symlink_out_of_the_root_is_refused(storage: LocalStorage, tmp_path: Path) -> None:
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / ("c" * 62)).write_bytes(b"secret")
    storage.root.mkdir(parents=True)
    (storage.root / "ab").symlink_to(outside, target_is_directory=True)
    with pytest.raises(InvalidKey, match="outside"):
        storage.open(VALID)


class FailingStream(io.RawIOBase):
    """Yields ``good`` bytes, then raises as a dropped connection would."""

    def __init__(self, good: int) -> None:
        self.left = good

    def readable(self) -> bool:
        return True

    def read(self, size: int = -1) -> bytes:
        if self.left <= 0:
            raise ConnectionResetError("client went away")
        n = min(self.left, size if size > 0 else self.left)
        self.left -= n
        return b"z" * n


def test_failure_mid_write_leaves_nothing(storage: LocalStorage) -> None:
    with pytest.raises(ConnectionResetError):
        storage.put_stream(FailingStream(3 * CHUNK_SIZE + 5), suffix=".jpg")
    assert visible_files(storage) == []
    assert list((storage.root / ".tmp").iterdir()) == []


def test_failure_while_moving_into_place_leaves_nothing(
    storage: LocalStorage, monkeypatch: pytest.MonkeyPatch
) -> None:
    def broken_replace(src: object, dst: object) -> None:
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", broken_replace)
    with pytest.raises(OSError, match="disk full"):
        storage.put_bytes(b"never visible")
    assert visible_files(storage) == []
    assert list((storage.root / ".tmp").iterdir()) == []


def test_max_bytes(storage: LocalStorage) -> None:
    data = b"q" * (CHUNK_SIZE + 10)
    key = storage.put_stream(io.BytesIO(data), max_bytes=len(data))
    assert storage.size(key) == len(data)
    with pytest.raises(ObjectTooLarge, match=str(len(data) - 1)):
        storage.put_stream(io.BytesIO(b"r" * len(data)), max_bytes=len(data) - 1)
    assert visible_files(storage) == [storage.path(key)]
    assert list((storage.root / ".tmp").iterdir()) == []


def test_put_file_streams_a_large_file(storage: LocalStorage, tmp_path: Path) -> None:
    size = 24 * 1024 * 1024 + 123
    source = tmp_path / "large.bin"
    expected = hashlib.sha256()
    with source.open("wb") as out:
        block = os.urandom(1024 * 1024)
        for _ in range(size // len(block)):
            out.write(block)
            expected.update(block)
        tail = os.urandom(size % len(block))
        out.write(tail)
        expected.update(tail)
    tracemalloc.start()
    try:
        key = storage.put_file(source, suffix=".bin")
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert digest_of(key) == expected.hexdigest()
    assert storage.size(key) == size
    assert peak < 4 * CHUNK_SIZE, f"peak {peak} bytes: the file was not streamed"


def test_a_damaged_object_is_caught_on_a_verified_read(storage: LocalStorage) -> None:
    key = storage.put_bytes(b"the original bytes", suffix=".jpg")
    assert storage.read_bytes(key) == b"the original bytes"
    assert storage.verified_path(key) == storage.path(key)
    path = storage.path(key)
    path.chmod(0o644)
    path.write_bytes(b"the original bytez")  # one byte of bit rot
    with pytest.raises(CorruptObject, match="damaged"):
        storage.read_bytes(key)
    with pytest.raises(CorruptObject):
        storage.verified_path(key)
    with pytest.raises(FileNotFoundError):
        storage.verified_path(key.replace(key[:2], "00", 1))


def test_a_full_disk_is_storage_unavailable_and_leaves_nothing(small_disk) -> None:
    storage = LocalStorage(small_disk.path / "objects")
    kept = storage.put_bytes(b"small and early")
    with pytest.raises(StorageUnavailable, match="storage is full"):
        storage.put_bytes(os.urandom(3 * 2**20))  # 3 MiB on a 2 MiB disk
    assert list((storage.root / ".tmp").iterdir()) == []
    assert storage.read_bytes(kept) == b"small and early"


def test_a_read_only_disk_is_storage_unavailable(small_disk) -> None:
    storage = LocalStorage(small_disk.path / "objects")
    kept = storage.put_bytes(b"written before")
    small_disk.read_only()
    try:
        with pytest.raises(StorageUnavailable, match="read-only"):
            storage.put_bytes(b"written after")
        assert storage.read_bytes(kept) == b"written before"
    finally:
        small_disk.writable()
