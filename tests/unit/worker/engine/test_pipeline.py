"""The whole pipeline on a real (small) library: events, reproducibility, errors, quality."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import skimage.data

from worker.engine import pipeline
from worker.engine.metrics import accuracy_at_distance
from worker.engine.params import Params, make_params
from worker.engine.store import Library

PARAMS = {"size": 256, "levels": 2, "initial_tiles": 8.0}


@pytest.fixture(scope="module")
def target() -> np.ndarray:
    return skimage.data.astronaut()[::2, ::2].astype(np.float32) / 255.0


@pytest.fixture(scope="module")
def events(sample_store: Path, target: np.ndarray) -> list:
    library = Library.open(sample_store)
    return list(pipeline.iter_events(target, library, make_params(PARAMS), rng=7))


def test_events_stream_passes_then_finishes(events) -> None:
    kinds = [e.type for e in events]
    assert kinds[0] == "stage" and kinds[-1] == "done"
    passes = [e for e in events if e.type == "pass"]
    assert [p.level for p in passes] == list(range(len(passes)))
    assert 1 <= len(passes) <= 2
    first = passes[0]
    assert first.collage.shape == (256, 256, 3)
    assert first.error_map.shape == (256, 256)
    if len(passes) == 2:
        assert first.active_overlay is not None and first.next_active == passes[1].n_active
    progress = [e for e in events if e.type == "progress"]
    assert progress and all(0 <= e.done <= e.total for e in progress)


def test_plan_describes_every_visible_tile(events) -> None:
    done = events[-1]
    plan = done.plan
    tiles = plan["tiles"]
    assert done.labels.max() == len(tiles) - 1
    assert sum(t["area"] for t in tiles) == 256 * 256
    for tile in tiles:
        r0, c0, r1, c1 = tile["bbox"]
        tr, tc = tile["translation"]
        h, w = tile["size"]
        # the placed photo covers the tile's final region
        assert tr <= r0 and tc <= c0 and tr + h >= r1 and tc + w >= c1
        assert len(tile["photo"]["sha256"]) == 64 and tile["photo"]["name"]
    assert plan["metrics"]["tiles"]["distinct_photos"] >= 2


def test_collage_is_more_accurate_than_a_flat_image(events, target) -> None:
    done = events[-1]
    flat = np.broadcast_to(target.reshape(-1, 3).mean(0), target.shape).astype(np.float32)
    flat_psnr = accuracy_at_distance(flat, target)["psnr_y"]["0.02"]
    uncorrected = done.plan["metrics"]["uncorrected"]["psnr_y"]["0.02"]
    corrected = done.plan["metrics"]["accuracy"]["psnr_y"]["0.02"]
    assert uncorrected > flat_psnr + 1.0
    # post-processing raises accuracy at a distance and keeps the photos' own detail
    assert corrected > uncorrected + 1.0
    assert done.plan["metrics"]["detail_correlation"]["median"] >= 0.8


def test_a_seed_reproduces_the_collage_exactly(sample_store, target, events) -> None:
    library = Library.open(sample_store)
    again = pipeline.run(target, library, make_params(PARAMS), rng=7)
    np.testing.assert_array_equal(again.result, events[-1].result)
    np.testing.assert_array_equal(again.labels, events[-1].labels)
    other = pipeline.run(target, library, make_params(PARAMS), rng=8)
    assert not np.array_equal(other.labels, events[-1].labels)


def test_invalid_parameters_fail_before_any_work(sample_store, target) -> None:
    library = Library.open(sample_store)
    stream = pipeline.iter_events(target, library, Params(s_roi=9.0), rng=0)
    with pytest.raises(ValueError, match=r"'s_roi' = 9.0 is out of range \[1.0, 3.0\]"):
        next(stream)


def test_a_library_too_small_fails_clearly(tmp_path, write_photos, target) -> None:
    from worker.engine.index import update_index

    sources = write_photos(1)
    list(update_index(sources, tmp_path / "one", workers=1))
    library = Library.open(tmp_path / "one")
    with pytest.raises(ValueError, match="at least 2"):
        next(pipeline.iter_events(target, library, make_params(PARAMS)))


def test_precomputed_features_give_the_same_collage(sample_store, target) -> None:
    from worker.engine.pipeline import features_key, prepare_features, run

    library = Library.open(sample_store)
    params = make_params({"size": 192, "levels": 2})
    features = prepare_features(target, params)
    plain = run(target, library, params, rng=3)
    cached = run(target, library, params, rng=3, features=features)
    np.testing.assert_array_equal(plain.result, cached.result)
    # the key changes with what the features depend on, not with other settings
    assert features_key("ab", params) != features_key("ab", params.replace(edge_floor=0.2))
    assert features_key("ab", params) == features_key("ab", params.replace(w_chroma=1.0))
    assert features_key("ab", params) != features_key("cd", params)
    # features of another size are not used
    other = prepare_features(target, params.replace(size=160))
    np.testing.assert_array_equal(run(target, library, params, rng=3, features=other).result,
                                  plain.result)
