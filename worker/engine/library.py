"""What the engine reads of a photo library: the :class:`PhotoLibrary` protocol.

:class:`worker.engine.store.Library` (an opened photo store) is the implementation;
the algorithm's modules (matching, the pipeline, the plan, recognition, rendering)
are typed against these protocols, not against the store. Photos are addressed by
their index ``i`` in ``[0, len(library))``, stable for one store version.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Protocol

import numpy as np

__all__ = ["PhotoLibrary", "PhotoSource"]


class PhotoSource(Protocol):
    """Where a print's photos come from: a tile's photo by its content hash, its
    original file if it is still there, its preview otherwise."""

    def index_of(self, sha256: str) -> int: ...
    def source_path(self, i: int) -> Path | None: ...
    def preview(self, i: int) -> np.ndarray: ...


class PhotoLibrary(PhotoSource, Protocol):
    """An indexed photo library as matching (thesis 4.4), compositing and the plan read it.

    ``hist`` is ``(N, W, 4, 8)`` (the windowed histograms of eq 4.7, ``W`` =
    ``len(hist_windows)``; channels Y, I, Q, tau), ``pyramid_shapes`` ``(N, L, 2)`` the
    height and width of each photo's feature pyramid levels, ``sizes`` ``(N, 2)`` the
    originals' height and width; ``names`` and ``sha256`` name each photo.
    """

    root: str | os.PathLike[str]
    names: Sequence[str]
    sha256: Sequence[str]
    sizes: np.ndarray
    hist: np.ndarray
    hist_windows: Sequence[float]
    pyramid_shapes: np.ndarray
    map_versions: Mapping[str, int]

    def __len__(self) -> int: ...
    def preview_pixels(self, i: int) -> np.ndarray:
        """``(M, N, 3)`` uint8 RGB of the preview; ``preview(i)`` is it times 1/255."""
    def features_u8(self, i: int, level: int) -> np.ndarray:
        """``(h, w, 4)`` uint8 quantised Y, I, Q, tau of pyramid ``level``."""
    def content(self, i: int) -> np.ndarray:
        """``(h, w)`` uint8 content map (:mod:`worker.engine.content`)."""
    def faces(self, i: int) -> np.ndarray:
        """``(K, 4)`` face boxes ``(r0, c0, r1, c1)`` in fractions of the photo."""
    def missing_map(self, name: str) -> list[int]:
        """The photos without the per-photo map ``name``."""
    def map_path(self, i: int, name: str) -> Path:
        """The file of photo ``i``'s map ``name`` (e.g. ``"sift"``)."""
