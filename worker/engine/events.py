"""The typed events of a collage run (:func:`worker.engine.pipeline.iter_events`).

One discriminated union, :data:`Event` (``type``): a stage started, progress within it,
one pass composited (its images, error map and metrics), the collage finished. The CLI
draws progress bars from them, the worker stores and publishes them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

__all__ = ["Event", "Finished", "PassDone", "Progress", "StageStarted"]


@dataclass(frozen=True)
class StageStarted:
    stage: str
    level: int | None = None
    type: Literal["stage"] = "stage"


@dataclass(frozen=True)
class Progress:
    stage: str
    done: int
    total: int
    level: int | None = None
    type: Literal["progress"] = "progress"


@dataclass(frozen=True)
class PassDone:
    """One refinement level composited: ``collage`` (H, W, 3) uncorrected RGB,
    ``error_map`` (H, W) ``E_final`` (eq 4.8) against the next level's edge map,
    ``active_overlay`` (H, W, 3) the collage with the next level's active tiles
    outlined (None after the last level)."""

    level: int
    collage: np.ndarray
    error_map: np.ndarray
    active_overlay: np.ndarray | None
    n_tiles: int
    n_active: int
    next_active: int
    metrics: dict[str, Any]
    type: Literal["pass"] = "pass"


@dataclass(frozen=True)
class Finished:
    """The corrected ``result`` and ``uncorrected`` collage (H, W, 3), the
    ``labels`` (H, W) int32 index into ``plan["tiles"]``, the JSON-ready plan."""

    result: np.ndarray
    uncorrected: np.ndarray
    labels: np.ndarray
    correction: np.ndarray
    strength: np.ndarray
    plan: dict[str, Any]
    type: Literal["done"] = "done"


Event = StageStarted | Progress | PassDone | Finished
