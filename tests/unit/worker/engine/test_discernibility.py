"""Tests of worker.engine.discernibility: the measure of a finished collage."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import skimage.data

from worker.engine import pipeline
from worker.engine.discernibility import RENDER_FACTOR, measure_collage, tile_verdicts
from worker.engine.params import make_params
from worker.engine.store import Library


@pytest.fixture(scope="module")
def library(sample_store: Path) -> Library:
    return Library.open(sample_store)


@pytest.fixture(scope="module")
def finished(library: Library) -> pipeline.Finished:
    target = skimage.data.astronaut()[::2, ::2].astype(np.float32) / 255.0
    params = make_params({"size": 256, "levels": 2, "initial_tiles": 8.0})
    return pipeline.run(target, library, params, rng=7)


def _measure(finished: pipeline.Finished, library: Library, correction: np.ndarray):
    return measure_collage(finished.plan, finished.labels, correction, finished.strength,
                           library)


def test_the_measure_reports_corrected_and_uncorrected_shares(finished, library) -> None:
    measured = _measure(finished, library, finished.correction)
    metrics = measured.metrics
    assert metrics["render_side"] == RENDER_FACTOR * 256
    assert (metrics["ratio"], metrics["min_inliers"]) == (0.75, 8)
    levels = {str(t["level"]) for t in finished.plan["tiles"]}
    for name in ("corrected", "uncorrected"):
        shares = metrics[name]
        assert 0.0 <= shares["area_share"] <= 1.0
        assert shares["tiles"] == len(finished.plan["tiles"])
        assert set(shares["levels"]) == levels
    # the library holds the target's own photo: some tiles show it recognisably
    assert measured.uncorrected.recognised.any()
    verdicts = tile_verdicts(measured)
    assert len(verdicts) == len(finished.plan["tiles"])
    assert sum(v["recognised"] for v in verdicts) == metrics["corrected"]["recognised_tiles"]
    assert set(measured.seconds) >= {"index", "render", "recognition", "total"}


def test_a_correction_that_paints_over_the_photos_lowers_the_corrected_share(
    finished, library
) -> None:
    none = _measure(finished, library, np.zeros_like(finished.correction))
    assert none.metrics["corrected"] == none.metrics["uncorrected"]
    rng = np.random.default_rng(0)
    smear = rng.uniform(-0.7, 0.7, finished.correction.shape).astype(np.float32)
    smeared = _measure(finished, library, smear)
    assert smeared.metrics["uncorrected"] == none.metrics["uncorrected"]
    assert (smeared.metrics["corrected"]["area_share"]
            < smeared.metrics["uncorrected"]["area_share"])


def test_labels_of_another_plan_are_refused(finished, library) -> None:
    with pytest.raises(ValueError, match="do not belong to this plan"):
        measure_collage(finished.plan, finished.labels[:10], finished.correction,
                        finished.strength, library)
    with pytest.raises(ValueError, match="factor must be >= 1"):
        measure_collage(finished.plan, finished.labels, finished.correction,
                        finished.strength, library, factor=0)
