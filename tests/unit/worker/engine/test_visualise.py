from __future__ import annotations

import numpy as np
import pytest

from worker.engine.visualise import error_heatmap


def test_heatmap_is_rgb_uint8_and_brighter_where_the_error_is_larger() -> None:
    errors = np.tile(np.linspace(0.0, 1.0, 64, dtype=np.float32), (8, 1))
    heat = error_heatmap(errors)
    assert heat.shape == (8, 64, 3) and heat.dtype == np.uint8
    brightness = heat.astype(int).sum(axis=2)[0]
    assert brightness[-1] > brightness[32] > brightness[0]


def test_outliers_saturate_instead_of_darkening_everything() -> None:
    errors = np.full((20, 20), 0.5, np.float32)
    errors[0, 0] = 1e6
    heat = error_heatmap(errors, percentile=99.0)
    # the bulk is scaled to the top of the colour map, not crushed near black
    assert heat[10, 10].astype(int).sum() > 500


def test_rejects_non_2d() -> None:
    with pytest.raises(ValueError, match="error_map"):
        error_heatmap(np.zeros((4, 4, 3)))
