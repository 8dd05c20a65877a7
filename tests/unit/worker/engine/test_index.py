"""Tests of worker.engine.index: the incremental index update."""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import save_image, synthetic_photo
from worker.engine import index
from worker.engine.color import IQ_BOUND
from worker.engine.descriptors import (
    PREVIEW_SIDE,
    PYRAMID_SIDES,
    describe_file,
    local_mean_histograms,
    pyramid,
    resize_long_side,
)
from worker.engine.index import (
    FileDuplicate,
    FileRejected,
    IndexEvent,
    IndexFinished,
    IndexProgress,
    IndexStarted,
    IndexSummary,
    find_images,
    index_folder,
    update_index,
)
from worker.engine.io import read_image, to_uint8
from worker.engine.store import TAU_GAIN, Library, StoreNotFoundError, photo_file

WritePhotos = Callable[..., dict[str, Path]]


def _run(events: Iterable[IndexEvent]) -> tuple[IndexSummary, list[IndexEvent]]:
    collected = list(events)
    assert isinstance(collected[0], IndexStarted)
    assert isinstance(collected[-1], IndexFinished)
    return collected[-1].summary, collected


def _index(sources: dict[str, Path], store: Path, **kwargs: int):
    kwargs.setdefault("workers", 1)
    return _run(update_index(sources, store, **kwargs))


# --------------------------------------------------------------------------- update_index


def test_round_trip_library_matches_descriptors_recomputed_from_the_files(
    tmp_path: Path, write_photos: WritePhotos
) -> None:
    sources = write_photos(3)
    sources["tall.png"] = save_image(tmp_path / "photos" / "tall.png",
                                     synthetic_photo(150, 60, seed=9))
    store = tmp_path / "store"
    summary, events = _index(sources, store)
    assert summary.added == summary.described == summary.photos == 4
    assert [e.done for e in events if isinstance(e, IndexProgress)] == [1, 2, 3, 4]
    library = Library.open(store)
    assert len(library) == 4
    assert sorted(library.names) == sorted(sources)
    step = np.array([1, 2 * IQ_BOUND, 2 * IQ_BOUND, 1 / TAU_GAIN]) / 255
    for i, name in enumerate(library.names):
        path = sources[name]
        rgb = read_image(path)
        np.testing.assert_array_equal(library.sizes[i], rgb.shape[:2])
        # the reference: float features of the file, resized as documented, not quantised
        top = resize_long_side(resize_long_side(to_uint8(rgb), PREVIEW_SIDE, enlarge=False),
                               PYRAMID_SIDES[0])
        reference = pyramid(top)
        for level, expected in enumerate(reference):
            got = library.features(i, level)
            assert got.shape == expected.shape
            error = np.abs(got - expected).reshape(-1, 4).max(axis=0)
            assert np.all(error <= step / 2 + 1e-5), (name, level, error)
        np.testing.assert_allclose(library.hist[i], local_mean_histograms(reference[-1]),
                                   atol=1e-6)
        assert np.abs(library.preview(i) - rgb).mean() < 0.05  # JPEG q90 of a noisy image
        assert read_image(library.thumbnail_path(i)).shape[:2] == reference[0].shape[:2]
        assert library.source_path(i) == path.absolute()


def test_duplicates_are_stored_once_with_both_names(
    tmp_path: Path, write_photos: WritePhotos
) -> None:
    sources = write_photos(2)
    copy = tmp_path / "photos" / "sub" / "copy.jpg"
    copy.parent.mkdir()
    copy.write_bytes(sources["photo-000.jpg"].read_bytes())
    sources["sub/copy.jpg"] = copy
    store = tmp_path / "store"
    summary, events = _index(sources, store)
    assert (summary.added, summary.described, summary.duplicates, summary.photos) == (2, 2, 1, 2)
    assert FileDuplicate("sub/copy.jpg", "photo-000.jpg") in events
    library = Library.open(store)
    assert len(library) == 2
    i = library.names.index("photo-000.jpg")
    assert library.all_names(i) == ["photo-000.jpg", "sub/copy.jpg"]
    # a later copy of indexed content is a duplicate too, and is not decoded
    later = tmp_path / "photos" / "later.jpg"
    later.write_bytes(sources["photo-001.jpg"].read_bytes())
    summary, events = _index({**sources, "later.jpg": later}, store)
    assert (summary.described, summary.duplicates, summary.unchanged) == (0, 1, 3)
    assert FileDuplicate("later.jpg", "photo-001.jpg") in events


def test_reindex_touches_only_new_and_changed_files(
    tmp_path: Path, write_photos: WritePhotos, monkeypatch: pytest.MonkeyPatch
) -> None:
    sources = write_photos(4)
    store = tmp_path / "store"
    _index(sources, store)
    manifest_before = (store / "manifest.json").read_bytes()

    # nothing changed: nothing hashed, decoded or written
    def no_hashing(paths):
        raise AssertionError(f"hashed {paths}")

    monkeypatch.setattr(index, "_hash_files", no_hashing)
    summary, events = _index(sources, store)
    assert events[0] == IndexStarted(total=4, to_process=0)
    assert (summary.unchanged, summary.added, summary.described) == (4, 0, 0)
    assert (store / "manifest.json").read_bytes() == manifest_before
    monkeypatch.undo()

    # one changed, one new
    save_image(sources["photo-001.jpg"], synthetic_photo(96, 128, seed=50), quality=90)
    sources.update(write_photos(1, start=10))
    summary, events = _index(sources, store)
    assert events[0] == IndexStarted(total=5, to_process=2)
    assert (summary.added, summary.described, summary.unchanged) == (2, 2, 3)
    assert summary.photos == 5  # the old content of photo-001 is forgotten
    library = Library.open(store)
    i = library.names.index("photo-001.jpg")
    np.testing.assert_array_equal(library.features_u8(i, 0),
                                  describe_file(sources["photo-001.jpg"]).pyramid[0])


def test_unchanged_size_and_mtime_means_the_file_is_not_read(
    tmp_path: Path, write_photos: WritePhotos
) -> None:
    sources = write_photos(2)
    store = tmp_path / "store"
    _index(sources, store)
    sha_before = Library.open(store).sha256
    path = sources["photo-000.jpg"]
    stat = path.stat()
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF  # different content, same size
    path.write_bytes(bytes(data))
    os.utime(path, ns=(stat.st_atime_ns, stat.st_mtime_ns))
    summary, _ = _index(sources, store)
    assert (summary.unchanged, summary.described) == (2, 0)
    assert Library.open(store).sha256 == sha_before
    # touching the file makes it a candidate: same content -> still unchanged, not decoded
    path.write_bytes(path.read_bytes())
    os.utime(sources["photo-001.jpg"], ns=(stat.st_atime_ns, stat.st_mtime_ns + 10**9))
    summary, events = _index(sources, store)
    assert events[0] == IndexStarted(total=2, to_process=2)
    assert summary.unchanged == 1  # photo-001: touched only
    assert summary.described == 1  # photo-000: its bytes really changed


def test_removed_files_are_forgotten_and_renamed_ones_not_redecoded(
    tmp_path: Path, write_photos: WritePhotos
) -> None:
    sources = write_photos(3)
    store = tmp_path / "store"
    _index(sources, store)
    gone = Library.open(store)
    gone_sha = gone.sha256[gone.names.index("photo-002.jpg")]
    sources.pop("photo-002.jpg").unlink()
    summary, _ = _index(sources, store)
    assert (summary.removed, summary.photos) == (1, 2)
    library = Library.open(store)
    assert "photo-002.jpg" not in library.names
    with pytest.raises(KeyError):
        library.index_of(gone_sha)
    assert not photo_file(store, gone_sha, "thumb").exists()
    # a rename: removed + added, but the content is not decoded again
    renamed = sources["photo-000.jpg"].with_name("renamed.jpg")
    sources.pop("photo-000.jpg").rename(renamed)
    sources["renamed.jpg"] = renamed
    summary, _ = _index(sources, store)
    assert (summary.removed, summary.added, summary.described, summary.photos) == (1, 1, 0, 2)
    assert sorted(Library.open(store).names) == ["photo-001.jpg", "renamed.jpg"]


def test_bad_files_are_reported_by_name_and_the_rest_indexed(
    tmp_path: Path, write_photos: WritePhotos
) -> None:
    folder = tmp_path / "photos"
    write_photos(2, folder=folder)
    good = (folder / "photo-000.jpg").read_bytes()
    (folder / "truncated.jpg").write_bytes(good[: len(good) // 2])
    (folder / "empty.png").write_bytes(b"")
    (folder / "notes.jpg").write_text("this is not a photo\n" * 10)
    save_image(folder / "huge.png", synthetic_photo(200, 300, seed=7))
    store = tmp_path / "store"
    summary, events = _run(index_folder(folder, store, workers=1, max_pixels=20_000))
    reasons = dict(summary.rejected)
    assert sorted(reasons) == ["empty.png", "huge.png", "notes.jpg", "truncated.jpg"]
    assert reasons["empty.png"] == "empty file"
    assert reasons["notes.jpg"] == "not an image (unrecognised format)"
    assert reasons["truncated.jpg"].startswith("truncated or corrupt JPEG")
    assert reasons["huge.png"] == "300x200 = 0.1 MP exceeds the limit of 0.0 MP"
    assert {e.name for e in events if isinstance(e, FileRejected)} == set(reasons)
    assert (summary.added, summary.photos) == (2, 2)
    assert sorted(Library.open(store).names) == ["photo-000.jpg", "photo-001.jpg"]
    # unchanged bad files are reported again without being decoded
    summary, events = _run(index_folder(folder, store, workers=1, max_pixels=20_000))
    assert dict(summary.rejected) == reasons
    assert events[0] == IndexStarted(total=6, to_process=0)
    # a larger limit retries the oversize one
    summary, _ = _run(index_folder(folder, store, workers=1, max_pixels=100_000))
    assert "huge.png" not in dict(summary.rejected)
    assert summary.photos == 3


def test_interrupted_run_keeps_exactly_the_committed_batches(
    tmp_path: Path, write_photos: WritePhotos, monkeypatch: pytest.MonkeyPatch
) -> None:
    sources = write_photos(5)
    store = tmp_path / "store"
    real_describe = index.describe_file
    calls = []

    def crash_on_fourth(source, **kwargs):
        calls.append(source)
        if len(calls) == 4:
            raise RuntimeError("simulated crash")
        return real_describe(source, **kwargs)

    monkeypatch.setattr(index, "describe_file", crash_on_fourth)
    seen: list[IndexEvent] = []
    with pytest.raises(RuntimeError, match="simulated crash"):
        for event in update_index(sources, store, workers=1, batch_size=2):
            seen.append(event)
    assert max(e.done for e in seen if isinstance(e, IndexProgress)) == 3
    library = Library.open(store)
    assert sorted(library.names) == ["photo-000.jpg", "photo-001.jpg"]  # batch 1 only
    for i in range(len(library)):
        assert library.features(i, 2).shape == (48, 64, 4)
    monkeypatch.undo()

    summary, _ = _index(sources, store, batch_size=2)
    assert (summary.unchanged, summary.added, summary.photos) == (2, 3, 5)
    manifest = json.loads((store / "manifest.json").read_text())
    on_disk = {p.name for p in (store / "segments").iterdir()}
    assert on_disk == {f"seg-{s}{ext}" for s in manifest["segments"] for ext in (".bin",
                                                                                 ".hist.npy")}
    assert not (store / ".writing").exists()
    thumbs = {p.name.split(".")[0] for p in (store / "photos").rglob("*.thumb.jpg")}
    assert thumbs == set(Library.open(store).sha256)


def test_abandoned_run_releases_the_store(tmp_path: Path, write_photos: WritePhotos) -> None:
    sources = write_photos(3)
    store = tmp_path / "store"
    events = update_index(sources, store, workers=1, batch_size=100)
    next(events)
    next(events)
    events.close()  # e.g. the consumer was cancelled
    with pytest.raises(StoreNotFoundError):
        Library.open(store)  # nothing was committed
    summary, _ = _index(sources, store)
    assert summary.photos == 3


def test_worker_processes_give_the_same_store(tmp_path: Path, write_photos: WritePhotos) -> None:
    sources = write_photos(6)
    copy = tmp_path / "photos" / "copy.jpg"
    copy.write_bytes(sources["photo-002.jpg"].read_bytes())
    sources["copy.jpg"] = copy
    (tmp_path / "photos" / "bad.jpg").write_bytes(b"\xff\xd8\xff garbage")
    sources["bad.jpg"] = tmp_path / "photos" / "bad.jpg"
    single, _ = _index(sources, tmp_path / "one", workers=1, batch_size=4)
    double, _ = _index(sources, tmp_path / "two", workers=2, batch_size=4)
    for field in ("added", "described", "duplicates", "rejected", "photos"):
        assert getattr(single, field) == getattr(double, field)
    one, two = Library.open(tmp_path / "one"), Library.open(tmp_path / "two")
    assert one.sha256 == two.sha256 and one.names == two.names
    np.testing.assert_array_equal(one.hist, two.hist)
    for i in range(len(one)):
        np.testing.assert_array_equal(one.features_u8(i, 0), two.features_u8(i, 0))


def test_find_images_skips_hidden_files_other_suffixes_and_the_store(
    tmp_path: Path, write_photos: WritePhotos
) -> None:
    folder = tmp_path / "photos"
    write_photos(2, folder=folder)
    write_photos(1, folder=folder / "nested" / "deeper", start=5)
    save_image(folder / "UPPER.JPG", synthetic_photo(20, 20, seed=8))
    save_image(folder / ".hidden.jpg", synthetic_photo(20, 20, seed=8))
    write_photos(1, folder=folder / ".thumbnails", start=6)
    (folder / "readme.txt").write_text("hello")
    store = folder / "store"
    _run(index_folder(folder, store, workers=1))
    found = find_images(folder, exclude=[store])
    assert sorted(found) == ["UPPER.JPG", "nested/deeper/photo-005.jpg", "photo-000.jpg",
                             "photo-001.jpg"]
    assert sorted(Library.open(store).names) == sorted(found)
    with pytest.raises(NotADirectoryError):
        find_images(folder / "readme.txt")


def test_update_index_validates_its_arguments(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="workers"):
        update_index({}, tmp_path, workers=0)
    with pytest.raises(ValueError, match="batch_size"):
        update_index({}, tmp_path, batch_size=0)
    summary, _ = _index({}, tmp_path / "store")
    assert summary.photos == 0


# --------------------------------------------------------------------------- per-photo maps


def _as_format_1(store: Path) -> None:
    """Turn a store into what the version before per-photo maps wrote."""
    manifest = json.loads((store / "manifest.json").read_text())
    manifest["format"] = 1
    del manifest["maps"]
    for sha, entry in manifest["photos"].items():
        del entry["maps"]
        photo_file(store, sha, "sift").unlink()
    (store / "manifest.json").write_text(json.dumps(manifest))


def test_index_writes_each_photos_sift_features_from_its_preview(
    tmp_path: Path, write_photos: WritePhotos
) -> None:
    from worker.engine.recognition import MAX_KEYPOINTS, decode_features, features_of_jpeg

    store = tmp_path / "store"
    _index(write_photos(2, size=(240, 320)), store)
    library = Library.open(store)
    assert library.missing_map("sift") == [] and library.map_versions == index.MAPS
    for i, sha in enumerate(library.sha256):
        stored = decode_features(library.map_path(i, "sift"))
        expected = features_of_jpeg(photo_file(store, sha, "preview").read_bytes())
        assert 0 < len(stored) <= MAX_KEYPOINTS
        np.testing.assert_array_equal(stored.descriptors, expected.descriptors)


def test_a_store_without_sift_features_is_upgraded_from_its_previews(
    tmp_path: Path, write_photos: WritePhotos
) -> None:
    from worker.engine.recognition import FeatureIndex, MissingFeaturesError, decode_features

    sources = write_photos(3, size=(240, 320))
    store = tmp_path / "store"
    _index(sources, store)
    fresh = {sha: decode_features(photo_file(store, sha, "sift")).descriptors
             for sha in Library.open(store).sha256}
    _as_format_1(store)
    old = Library.open(store)  # an old store still opens for matching...
    assert old.missing_map("sift") == [0, 1, 2]
    with pytest.raises(MissingFeaturesError, match="run `photocollage index` on it again"):
        FeatureIndex.for_library(old)  # ...but cannot be measured
    photo_file(store, old.sha256[0], "preview").unlink()  # this one comes from its original

    summary, events = _index(sources, store)
    assert [e for e in events if isinstance(e, index.MapsUpgraded)] == [
        index.MapsUpgraded("sift", 3, 3)]
    assert (summary.upgraded, summary.described, summary.unchanged) == (3, 0, 3)
    assert json.loads((store / "manifest.json").read_text())["format"] == 2
    library = Library.open(store)
    assert library.missing_map("sift") == []
    assert photo_file(store, old.sha256[0], "preview").is_file()
    for i, sha in enumerate(library.sha256):  # the same features as a fresh index
        np.testing.assert_array_equal(decode_features(library.map_path(i, "sift")).descriptors,
                                      fresh[sha])
    assert len(FeatureIndex.for_library(library)) == 3
    summary, events = _index(sources, store)  # nothing left to upgrade
    assert summary.upgraded == 0 and not any(isinstance(e, index.MapsUpgraded) for e in events)


def test_an_upgrade_that_finds_neither_preview_nor_original_says_so(
    tmp_path: Path, write_photos: WritePhotos
) -> None:
    sources = write_photos(3, size=(240, 320))
    store = tmp_path / "store"
    _index(sources, store)
    _as_format_1(store)
    library = Library.open(store)
    lost = library.names[1]
    photo_file(store, library.sha256[1], "preview").unlink()
    # its original now holds other bytes, with the size and mtime the store knows
    path = sources[lost]
    stat = path.stat()
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))
    os.utime(path, ns=(stat.st_atime_ns, stat.st_mtime_ns))

    summary, events = _index(sources, store)
    rejected = [e for e in events if isinstance(e, FileRejected)]
    assert [e.name for e in rejected] == [lost]
    assert "cannot upgrade the store: its stored preview is unreadable" in rejected[0].reason
    assert "add the photo again" in rejected[0].reason
    assert summary.upgraded == 2 and summary.photos == 2
    assert lost not in Library.open(store).names
