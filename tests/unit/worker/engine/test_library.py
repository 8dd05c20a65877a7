"""Tests of worker.engine.library: the store's Library is what the engine types against."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from worker.engine.library import PhotoLibrary, PhotoSource
from worker.engine.store import Library


def _members(protocol: type) -> set[str]:
    """The attributes and methods a protocol (and the protocols it extends) names."""
    names: set[str] = set()
    for cls in protocol.__mro__:
        if cls in (PhotoLibrary, PhotoSource):
            names |= {n for n in vars(cls) if not n.startswith("_")}
            names |= set(getattr(cls, "__annotations__", {}))
    return names | {"__len__"}


def test_an_opened_store_has_every_member_the_protocols_name(sample_store: Path) -> None:
    library = Library.open(sample_store)
    missing = {name for name in _members(PhotoLibrary) if not hasattr(library, name)}
    assert not missing
    assert {"index_of", "source_path", "preview"} <= _members(PhotoLibrary)
    n = len(library)
    assert library.hist.shape[0] == library.sizes.shape[0] == library.pyramid_shapes.shape[0] == n
    assert library.features_u8(0, 0).dtype == np.uint8
    assert library.faces(0).shape[1] == 4
    assert library.index_of(library.sha256[0]) == 0


def test_preview_pixels_are_the_previews_8_bit_values_exactly(sample_store: Path) -> None:
    library = Library.open(sample_store)
    for i in range(len(library)):
        pixels = library.preview_pixels(i)
        assert pixels.dtype == np.uint8 and pixels.ndim == 3 and pixels.shape[2] == 3
        # the pipeline's cache turns them back into the float preview, bit for bit
        np.testing.assert_array_equal(pixels.astype(np.float32) * np.float32(1.0 / 255.0),
                                      library.preview(i))
