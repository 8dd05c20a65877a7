"""The plan of a finished collage (ALGORITHM.md section 8: outputs worth keeping).

For every visible tile: the library photo, its size and translation in working
pixels (from which :mod:`worker.engine.render` renders the collage at any size),
the level that made it, its box, area and match energy; with the parameters,
the stage timings and the metrics. ``collage.json`` is this plan.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .library import PhotoLibrary
from .params import Params
from .tiling import Tiling

__all__ = ["PLAN_FORMAT", "PlacedTile", "collage_plan"]

#: Version of the plan's layout (``format`` in ``collage.json``).
PLAN_FORMAT = 1


@dataclass
class PlacedTile:
    """A tile as composited: the photo, where it sits, and which level made it."""

    photo: int
    level: int
    size: tuple[int, int]
    offset: tuple[int, int]
    energy: float


def collage_plan(placed: Sequence[PlacedTile], labels: np.ndarray, library: PhotoLibrary,
                 params: Params, timings: Mapping[str, float], report: dict[str, Any]
                 ) -> dict[str, Any]:
    """The JSON-ready plan: ``placed[i]`` is the tile labelled ``i`` in ``labels``
    (H, W), every label in ``[0, len(placed))`` visible."""
    boxes = Tiling(np.zeros((len(placed), 2)), labels).bboxes()
    areas = np.bincount(labels.ravel(), minlength=len(placed))
    tiles = []
    for i, tile in enumerate(placed):
        height = int(library.sizes[tile.photo][0])
        tiles.append({
            "id": i,
            "photo": {"sha256": library.sha256[tile.photo], "name": library.names[tile.photo]},
            "level": tile.level,
            "size": list(tile.size),
            "scale": tile.size[0] / height,
            "translation": list(tile.offset),
            "bbox": [int(v) for v in boxes[i]],
            "area": int(areas[i]),
            "energy": tile.energy,
        })
    return {
        "format": PLAN_FORMAT,
        "size": list(labels.shape),
        "params": params.to_dict(),
        "timings": {k: round(v, 4) for k, v in timings.items()},
        "tiles": tiles,
        "metrics": report,
    }
