"""Reading a stored deep-zoom pyramid (services.pyramids): its descriptor and tiles by
name from the one zip, a tile outside it not found, the open zips bounded."""

from __future__ import annotations

import io
import zipfile

import pytest

from backend.services import pyramids
from backend.services.errors import NotFound
from backend.storage import LocalStorage


def pyramid(storage: LocalStorage, tag: str) -> str:
    """A stored pyramid whose descriptor and tiles name ``tag``; its key."""
    data = io.BytesIO()
    with zipfile.ZipFile(data, "w", compression=zipfile.ZIP_STORED) as archive:
        archive.writestr("zoom.dzi", f"<Image {tag}/>")
        for level, col, row in ((0, 0, 0), (9, 1, 2)):
            archive.writestr(f"zoom_files/{level}/{col}_{row}.jpg", f"{tag} {level} {col} {row}")
    return storage.put_bytes(data.getvalue(), suffix=".zip")


def test_the_descriptor_and_a_tile_are_read_by_their_place(storage: LocalStorage) -> None:
    key = pyramid(storage, "a")
    assert pyramids.descriptor(storage, key) == b"<Image a/>"
    assert pyramids.tile(storage, key, 9, 1, 2) == b"a 9 1 2"  # column 1, row 2
    for place in [(9, 2, 1), (10, 0, 0), (0, -1, 0), (-1, 0, 0)]:
        with pytest.raises(NotFound) as outside:
            pyramids.tile(storage, key, *place)
        assert outside.value.code == "tile_not_found"


def test_more_pyramids_than_stay_open_are_all_still_read(storage: LocalStorage) -> None:
    keys = [pyramid(storage, str(n)) for n in range(pyramids.OPEN_PYRAMIDS + 3)]
    for _ in range(2):
        for n, key in enumerate(keys):
            assert pyramids.tile(storage, key, 0, 0, 0) == f"{n} 0 0 0".encode()
    assert len(pyramids._open) <= pyramids.OPEN_PYRAMIDS
