"""Tests of worker.engine.store: quantisation, the packed format, writer and Library."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import synthetic_photo
from worker.engine.color import IQ_BOUND
from worker.engine.io import encode_jpeg
from worker.engine.store import (
    TAU_GAIN,
    Library,
    PhotoRecord,
    StoreError,
    StoreLockedError,
    StoreNotFoundError,
    StoreWriter,
    dequantise,
    photo_file,
    quantise,
)

SIDES = (16, 8, 4)
WINDOWS = (0.5, 0.25)


def _open_writer(root: Path, **kwargs: int):
    return StoreWriter.open(root, pyramid_sides=SIDES, hist_windows=WINDOWS, **kwargs)


def _record(seed: int) -> PhotoRecord:
    """A fake photo: random pyramid of SIDES (landscape 4:3), random normalised histograms."""
    rng = np.random.default_rng(seed)
    shapes = [(round(side * 3 / 4), side) for side in SIDES]
    pyramid = tuple(rng.integers(0, 256, size=(h, w, 4), dtype=np.uint8) for h, w in shapes)
    hist = rng.random((len(WINDOWS), 4, 8)).astype(np.float32)
    hist /= hist.sum(axis=2, keepdims=True)
    sha = hashlib.sha256(f"photo {seed}".encode()).hexdigest()
    return PhotoRecord(sha, pyramid, hist, height=300 + seed, width=400 + seed)


def _write_jpegs(root: Path, record: PhotoRecord) -> None:
    for kind in ("thumb", "preview"):
        path = photo_file(root, record.sha256, kind)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(encode_jpeg(synthetic_photo(12, 16, seed=1), 80))


def _add(writer: StoreWriter, records: list[PhotoRecord], root: Path) -> None:
    for record in records:
        _write_jpegs(root, record)
    writer.add_photos(records)
    for record in records:
        name = f"{record.sha256[:6]}.jpg"
        writer.set_file(name, size=1, mtime_ns=1, sha256=record.sha256, source=str(root / name))


# --------------------------------------------------------------------------- quantisation


def test_quantise_round_trips_within_half_a_step() -> None:
    rng = np.random.default_rng(0)
    features = np.stack(
        [
            rng.uniform(0, 1, (20, 30)),
            rng.uniform(-IQ_BOUND, IQ_BOUND, (20, 30)),
            rng.uniform(-IQ_BOUND, IQ_BOUND, (20, 30)),
            rng.uniform(0, 1 / TAU_GAIN, (20, 30)),
        ],
        axis=2,
    ).astype(np.float32)
    quantised = quantise(features)
    assert quantised.dtype == np.uint8
    step = np.array([1, 2 * IQ_BOUND, 2 * IQ_BOUND, 1 / TAU_GAIN]) / 255
    error = np.abs(dequantise(quantised) - features).reshape(-1, 4).max(axis=0)
    assert np.all(error <= step / 2 + 1e-6)
    # the ends of each range map to 0 and 255
    ends = np.array([[[0, -IQ_BOUND, -IQ_BOUND, 0], [1, IQ_BOUND, IQ_BOUND, 1 / TAU_GAIN]]],
                    dtype=np.float32)
    np.testing.assert_array_equal(quantise(ends), [[[0, 0, 0, 0], [255, 255, 255, 255]]])


def test_quantise_clips_out_of_range_values() -> None:
    features = np.array([[[-0.5, -1.0, 2.0, 3.0]]], dtype=np.float32)
    np.testing.assert_array_equal(quantise(features), [[[0, 0, 255, 255]]])


def test_quantise_rejects_wrong_shapes_and_types() -> None:
    with pytest.raises(ValueError, match=r"\(h, w, 4\)"):
        quantise(np.zeros((4, 4, 3), dtype=np.float32))
    with pytest.raises(ValueError, match="uint8"):
        dequantise(np.zeros((4, 4, 4), dtype=np.float32))


# --------------------------------------------------------------------------- writer + Library


def test_written_photos_read_back_exactly(tmp_path: Path) -> None:
    records = [_record(seed) for seed in range(5)]
    with _open_writer(tmp_path) as writer:
        _add(writer, records[:3], tmp_path)
        writer.commit()
        _add(writer, records[3:], tmp_path)
        writer.finish()
    library = Library.open(tmp_path)
    assert len(library) == 5
    assert library.sha256 == sorted(r.sha256 for r in records)
    assert library.hist.shape == (5, len(WINDOWS), 4, 8)
    assert library.hist.dtype == np.float32
    assert library.hist_windows == WINDOWS
    assert library.pyramid_sides == SIDES
    for record in records:
        i = library.index_of(record.sha256)
        assert library.names[i] == f"{record.sha256[:6]}.jpg"
        np.testing.assert_array_equal(library.hist[i], record.hist)
        np.testing.assert_array_equal(library.sizes[i], [record.height, record.width])
        for level, expected in enumerate(record.pyramid):
            view = library.features_u8(i, level)
            np.testing.assert_array_equal(view, expected)
            assert not view.flags.writeable
            np.testing.assert_allclose(library.features(i, level), dequantise(expected))
        assert library.thumbnail_path(i).is_file()
        assert library.preview(i).shape == (12, 16, 3)
        assert library.source_path(i) is None  # the fake sources do not exist
    with pytest.raises(IndexError):
        library.features_u8(0, len(SIDES))
    with pytest.raises(IndexError):
        library.features_u8(5, 0)
    with pytest.raises(KeyError):
        library.index_of("0" * 64)


def test_source_path_is_the_first_existing_original(tmp_path: Path) -> None:
    record = _record(0)
    original = tmp_path / "b.jpg"
    original.write_bytes(b"x")
    with _open_writer(tmp_path / "store") as writer:
        _write_jpegs(tmp_path / "store", record)
        writer.add_photos([record])
        writer.set_file("a.jpg", size=1, mtime_ns=1, sha256=record.sha256,
                        source=str(tmp_path / "a.jpg"))
        writer.set_file("b.jpg", size=1, mtime_ns=1, sha256=record.sha256, source=str(original))
        writer.finish()
    library = Library.open(tmp_path / "store")
    assert library.names == ["a.jpg"]
    assert library.all_names(0) == ["a.jpg", "b.jpg"]
    assert library.source_path(0) == original


def test_missing_or_empty_store_has_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(StoreNotFoundError, match=r"no photo store at .*run `photocollage index`"):
        Library.open(tmp_path / "nothing")
    with _open_writer(tmp_path / "empty") as writer:
        writer.finish()
    with pytest.raises(StoreNotFoundError, match="holds no photos"):
        Library.open(tmp_path / "empty")
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "manifest.json").write_text('{"format": 99}')
    with pytest.raises(StoreError, match="format 99"):
        Library.open(tmp_path / "bad")


def test_only_one_writer_at_a_time(tmp_path: Path) -> None:
    with (
        _open_writer(tmp_path),
        pytest.raises(StoreLockedError, match="another process"),
        _open_writer(tmp_path),
    ):
        pass
    with _open_writer(tmp_path):  # released
        pass


def test_uncommitted_changes_are_not_visible(tmp_path: Path) -> None:
    records = [_record(seed) for seed in range(4)]
    with _open_writer(tmp_path) as writer:
        _add(writer, records[:2], tmp_path)
        writer.commit()
    with pytest.raises(RuntimeError, match="crash"), _open_writer(tmp_path) as writer:
        _add(writer, records[2:], tmp_path)
        raise RuntimeError("crash")
    library = Library.open(tmp_path)
    assert sorted(library.sha256) == sorted(r.sha256 for r in records[:2])
    # the crashed writer's segment and JPEG files are swept by the next writer
    with _open_writer(tmp_path) as writer:
        writer.finish()
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    on_disk = {p.name for p in (tmp_path / "segments").iterdir()}
    expected = {f"seg-{seg}{ext}" for seg in manifest["segments"] for ext in (".bin", ".hist.npy")}
    assert on_disk == expected
    for record in records[2:]:
        assert not photo_file(tmp_path, record.sha256, "thumb").exists()
    for record in records[:2]:
        assert photo_file(tmp_path, record.sha256, "thumb").exists()


def test_stray_segment_and_temporary_files_are_swept(tmp_path: Path) -> None:
    with _open_writer(tmp_path) as writer:
        _add(writer, [_record(0)], tmp_path)
        writer.finish()
    stray = [tmp_path / "segments" / "seg-deadbeef.bin", tmp_path / "segments" / ".seg-x.tmp",
             tmp_path / ".manifest.json.abc.tmp"]
    for path in stray:
        path.write_bytes(b"junk")
    with _open_writer(tmp_path):
        pass
    assert not any(path.exists() for path in stray)
    assert len(Library.open(tmp_path)) == 1


def test_finish_drops_nameless_photos_and_compacts_sparse_segments(tmp_path: Path) -> None:
    records = [_record(seed) for seed in range(10)]
    with _open_writer(tmp_path, compact_below=1) as writer:
        _add(writer, records, tmp_path)
        writer.finish()
    (old_segment,) = json.loads((tmp_path / "manifest.json").read_text())["segments"]
    with _open_writer(tmp_path, compact_below=1) as writer:
        for record in records[:6]:
            writer.forget_file(f"{record.sha256[:6]}.jpg")
        dropped = writer.finish()
    assert sorted(dropped) == sorted(r.sha256 for r in records[:6])
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    assert old_segment not in manifest["segments"]
    assert [entry["photos"] for entry in manifest["segments"].values()] == [4]
    assert not (tmp_path / "segments" / f"seg-{old_segment}.bin").exists()
    library = Library.open(tmp_path)
    assert sorted(library.sha256) == sorted(r.sha256 for r in records[6:])
    for record in records[6:]:
        i = library.index_of(record.sha256)
        for level, expected in enumerate(record.pyramid):
            np.testing.assert_array_equal(library.features_u8(i, level), expected)
        np.testing.assert_array_equal(library.hist[i], record.hist)
    for record in records[:6]:
        assert not photo_file(tmp_path, record.sha256, "preview").exists()


def test_small_segments_are_merged(tmp_path: Path) -> None:
    records = [_record(seed) for seed in range(6)]
    for start in range(0, 6, 2):
        with _open_writer(tmp_path, compact_below=4) as writer:
            _add(writer, records[start:start + 2], tmp_path)
            writer.finish()
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    assert sum(entry["photos"] for entry in manifest["segments"].values()) == 6
    assert len(manifest["segments"]) <= 2
    library = Library.open(tmp_path)
    for record in records:
        np.testing.assert_array_equal(
            library.features_u8(library.index_of(record.sha256), 0), record.pyramid[0]
        )


def test_store_with_other_descriptor_parameters_starts_afresh(tmp_path: Path) -> None:
    with _open_writer(tmp_path) as writer:
        _add(writer, [_record(0)], tmp_path)
        writer.finish()
    with StoreWriter.open(tmp_path, pyramid_sides=(32, 16), hist_windows=WINDOWS) as writer:
        assert len(writer) == 0
        assert not writer.files
        writer.finish()
    assert not list((tmp_path / "segments").iterdir())
    assert not list((tmp_path / "photos").rglob("*.jpg"))


def test_maps_of_another_version_are_dropped_and_files_go_with_their_photo(
    tmp_path: Path,
) -> None:
    records = [_record(0), _record(1)]
    with _open_writer(tmp_path, maps={"sift": 1}) as writer:
        _add(writer, records, tmp_path)
        assert writer.missing_map("sift") == sorted(r.sha256 for r in records)
        for record in records:
            photo_file(tmp_path, record.sha256, "sift").write_bytes(b"x")
        writer.set_maps("sift", {r.sha256: 5 for r in records})
        assert writer.missing_map("sift") == []
        writer.finish()
    library = Library.open(tmp_path)
    assert library.missing_map("sift") == [] and library.map_versions == {"sift": 1}
    with _open_writer(tmp_path, maps={"sift": 2}) as writer:  # a new version of the map
        assert writer.missing_map("sift") == sorted(r.sha256 for r in records)
        writer.forget_file(f"{records[0].sha256[:6]}.jpg")
        writer.finish()
    assert not photo_file(tmp_path, records[0].sha256, "sift").exists()
    library = Library.open(tmp_path)
    assert library.missing_map("sift") == [0] and library.map_versions == {"sift": 2}
    with pytest.raises(ValueError, match="kind must be one of"):
        photo_file(tmp_path, records[0].sha256, "nope")
