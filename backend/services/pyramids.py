"""Reading a stored deep-zoom pyramid: its DZI descriptor and its tiles.

A pyramid is one stored object, an uncompressed zip in the Deep Zoom layout that the
print job wrote (``zoom.dzi`` and ``zoom_files/<level>/<col>_<row>.jpg``, see
``worker/print_files.py``). A tile is read from the zip by its member name; the zip's
directory of a few thousand entries is read once per object and kept for the most
recently used pyramids (objects never change: their key is their content's hash).
"""

from __future__ import annotations

import threading
import zipfile
from collections import OrderedDict
from pathlib import Path

from backend.services.errors import NotFound
from backend.storage import Storage

#: The pyramid's name inside its zip.
NAME = "zoom"
#: How many pyramids keep their zip open (their directory read).
OPEN_PYRAMIDS = 16

_open: OrderedDict[Path, zipfile.ZipFile] = OrderedDict()
_lock = threading.Lock()


def _archive(path: Path) -> zipfile.ZipFile:
    """The open zip at ``path``, from the cache (least recently used ones are closed)."""
    with _lock:
        archive = _open.get(path)
        if archive is not None:
            _open.move_to_end(path)
            return archive
        archive = _open[path] = zipfile.ZipFile(path)
        while len(_open) > OPEN_PYRAMIDS:
            _open.popitem(last=False)[1].close()
        return archive


def _member(storage: Storage, key: str, name: str) -> bytes:
    try:
        return _archive(storage.path(key)).read(name)
    except KeyError:
        raise NotFound(f"the pyramid has no {name}", code="tile_not_found") from None


def descriptor(storage: Storage, key: str) -> bytes:
    """The DZI XML of the pyramid stored at ``key``."""
    return _member(storage, key, f"{NAME}.dzi")


def tile(storage: Storage, key: str, level: int, col: int, row: int) -> bytes:
    """The JPEG tile ``(level, col, row)`` of the pyramid at ``key``; :class:`NotFound`
    for one outside it."""
    if min(level, col, row) < 0:
        raise NotFound("no such tile", code="tile_not_found")
    return _member(storage, key, f"{NAME}_files/{level}/{col}_{row}.jpg")
