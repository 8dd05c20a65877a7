"""How much a print enlarges its tiles' photos (worker.printing.enlargement), against the
originals' sizes of a real photo store."""

from __future__ import annotations

from pathlib import Path

import pytest

from worker.engine.store import Library
from worker.printing import SHARP_UPSCALE, enlargement


def _plan(library: Library, tile_sizes: list[tuple[int, int]]) -> dict:
    """A 100 x 200 plan whose tiles show the store's first photos at ``tile_sizes``."""
    return {"size": [100, 200], "tiles": [
        {"size": list(size), "photo": {"sha256": library.sha256[i]}}
        for i, size in enumerate(tile_sizes)]}


def test_the_largest_factor_and_the_soft_tiles_are_counted_per_original(
        sample_store: Path) -> None:
    library = Library.open(sample_store)
    (h0, w0), (h1, w1) = ((int(v) for v in library.sizes[i]) for i in (0, 1))
    # a print of long side 2000 of the 200-wide plan is 10 times the plan: tile 0 shows
    # its photo at half the original's size (5x enlarged: soft), tile 1 at a fortieth
    plan = _plan(library, [(h0 // 2, w0 // 2), (h1 // 40, w1 // 40)])
    worst, soft = enlargement(plan, library, 2000)
    assert worst == pytest.approx(5.0, abs=0.1) and worst > SHARP_UPSCALE
    assert soft == 1


def test_a_print_at_the_plans_own_size_enlarges_nothing_it_shows_smaller(
        sample_store: Path) -> None:
    library = Library.open(sample_store)
    height, width = (int(v) for v in library.sizes[0])
    plan = _plan(library, [(height // 4, width // 4)])
    assert enlargement(plan, library, 200) == (pytest.approx(0.25, abs=0.01), 0)
