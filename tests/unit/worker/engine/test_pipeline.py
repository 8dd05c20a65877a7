"""The whole pipeline on a real (small) library: events, reproducibility, errors, quality."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import skimage.data

from worker.engine import parallel, pipeline
from worker.engine.metrics import accuracy_at_distance
from worker.engine.params import make_params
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
    assert [p.level for p in passes] == list(range(PARAMS["levels"]))  # no level skipped
    first = passes[0]
    assert first.collage.shape == (256, 256, 3)
    assert first.error_map.shape == (256, 256)
    assert first.active_overlay is not None and first.next_active == passes[1].n_active
    assert passes[-1].active_overlay is None and passes[-1].next_active == 0
    progress = [e for e in events if e.type == "progress"]
    assert progress and all(0 <= e.done <= e.total for e in progress)


def test_every_level_refines_its_worst_tiles_and_the_error_drops(sample_store: Path,
                                                                 target: np.ndarray) -> None:
    """A refinement that stopped after the first pass, refined no tile, or made the
    collage worse fails here: each of the three levels yields its pass, level 0 matches
    every tile, each later level the worst ``floor(refine_fraction * K)`` of its K tiles
    (all of which have error left on this target), and the collage gets closer to the
    target from pass to pass."""
    params = make_params(PARAMS | {"levels": 3})
    passes = [e for e in pipeline.iter_events(target, Library.open(sample_store), params, rng=7)
              if e.type == "pass"]
    assert [p.level for p in passes] == [0, 1, 2]
    assert passes[0].n_active == passes[0].n_tiles > 0
    for before, after in zip(passes, passes[1:], strict=False):
        expected = int(np.floor(params.refine_fraction * after.n_tiles + 1e-9))
        assert after.n_tiles > before.n_tiles
        assert before.next_active == after.n_active == expected > 0, after.level
    assert passes[-1].next_active == 0
    errors = [float(np.mean((p.collage - target) ** 2)) for p in passes]
    assert all(b < a for a, b in zip(errors, errors[1:], strict=False)), errors
    psnr = [p.metrics["psnr_y"]["0.02"] for p in passes]
    assert all(b > a for a, b in zip(psnr, psnr[1:], strict=False)), psnr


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


# ----------------------------------------------------------------- balanced use (max_uses)

#: About 20 tiles (9 at level 0, 11 refined) from the 24 sample photos.
USE_PARAMS = {"size": 256, "levels": 2, "initial_tiles": 40.0, "repetition_penalty": 0.0}


def _uses(done) -> dict[str, int]:
    """Tiles per photo in a Finished event's plan."""
    counts: dict[str, int] = {}
    for tile in done.plan["tiles"]:
        key = tile["photo"]["sha256"]
        counts[key] = counts.get(key, 0) + 1
    return counts


class _Counting:
    """A ``MatchRunner`` around ``runner`` that also records its calls (one per pass plus
    one per re-match round), with ``runner``'s executor."""

    def __init__(self, runner: parallel.MatchRunner) -> None:
        self.runner = runner
        self.calls: list[list] = []

    @property
    def executor(self):
        return self.runner.executor

    def __call__(self, jobs, target, params):
        self.calls.append([job.exclude for job in jobs])
        yield from self.runner(jobs, target, params)


def _counting(runner: parallel.MatchRunner) -> tuple[_Counting, list[list]]:
    counting = _Counting(runner)
    return counting, counting.calls


@pytest.fixture(scope="module")
def free_use(sample_store, target):
    return pipeline.run(target, Library.open(sample_store), make_params(USE_PARAMS), rng=7)


def test_max_uses_1_places_no_photo_twice(sample_store, target, free_use) -> None:
    from worker.engine.params import planned_tiles

    library = Library.open(sample_store)
    params = make_params(USE_PARAMS | {"max_uses": 1})
    assert planned_tiles(params, target.shape) <= len(library)
    # without the limit this seed repeats photos: the limit has work to do
    assert max(_uses(free_use).values()) >= 2
    runner, calls = _counting(parallel.local_runner(library))
    events = list(pipeline.iter_events(target, library, params, rng=7, runner=runner))
    done = events[-1]
    assert max(_uses(done).values()) == 1
    # the used-up photos' tiles were matched again, without them, through the runner
    passes = [e for e in events if e.type == "pass"]
    assert len(calls) > len(passes)
    assert any(excluded for call in calls[1:] for excluded in call)
    assert sum(p.n_active for p in passes) == len(done.plan["tiles"])


def test_max_uses_2_places_no_photo_more_than_twice(sample_store, target, free_use) -> None:
    library = Library.open(sample_store)
    assert max(_uses(free_use).values()) > 2
    done = pipeline.run(target, library, make_params(USE_PARAMS | {"max_uses": 2}), rng=7)
    assert max(_uses(done).values()) == 2


def test_a_limit_that_never_binds_changes_nothing(sample_store, target, free_use) -> None:
    library = Library.open(sample_store)
    loose = pipeline.run(target, library, make_params(USE_PARAMS | {"max_uses": 1000}), rng=7)
    np.testing.assert_array_equal(loose.result, free_use.result)
    np.testing.assert_array_equal(loose.labels, free_use.labels)


def test_too_few_photos_for_max_uses_fail_before_any_event(sample_store, target) -> None:
    from worker.engine.params import planned_tiles

    library = Library.open(sample_store)
    params = make_params(USE_PARAMS | {"max_uses": 1, "initial_tiles": 80.0})
    tiles = planned_tiles(params, target.shape)
    assert tiles > len(library) == 24
    stream = pipeline.iter_events(target, library, params, rng=7)
    with pytest.raises(ValueError) as info:
        next(stream)
    message = str(info.value)
    assert f"max_uses = 1 needs at least {tiles} photos for {tiles} tiles" in message
    assert f"this library has 24. Add {tiles - 24} photos" in message
    assert f"allow each photo {-(-tiles // 24)} times" in message


def test_spread_photos_uses_more_distinct_photos(sample_store, target, free_use) -> None:
    from worker.engine.params import planned_tiles

    library = Library.open(sample_store)
    # no more tiles than photos: no photo comes back
    spread = pipeline.run(target, library, make_params(USE_PARAMS | {"spread_photos": 1}), rng=7)
    assert len(_uses(spread)) == len(spread.plan["tiles"]) > len(_uses(free_use))
    # more tiles than photos: some photo must come back, but as few times as possible
    params = make_params({"size": 256, "levels": 2, "initial_tiles": 60.0,
                          "refine_fraction": 0.25})
    plain = pipeline.run(target, library, params, rng=7)
    spread = pipeline.run(target, library, params.replace(spread_photos=1), rng=7)
    assert len(_uses(spread)) > len(_uses(plain))
    tiles = planned_tiles(params, target.shape)
    assert tiles > len(library)
    assert max(_uses(spread).values()) <= -(-tiles // len(library)) < max(_uses(plain).values())


def test_max_uses_is_deterministic_and_the_same_through_a_process_pool(sample_store,
                                                                      target) -> None:
    library = Library.open(sample_store)
    params = make_params(USE_PARAMS | {"max_uses": 1})
    here = pipeline.run(target, library, params, rng=7)
    again = pipeline.run(target, library, params, rng=7)
    np.testing.assert_array_equal(here.result, again.result)
    with parallel.process_pool(2, preload=["worker.engine.pipeline"]) as pool:
        runner, calls = _counting(parallel.executor_runner(pool, str(sample_store)))
        pooled = pipeline.run(target, library, params, rng=7, runner=runner)
    assert len(calls) > params.levels  # the re-match rounds ran in the pool too
    assert [t["photo"] for t in pooled.plan["tiles"]] == [t["photo"] for t in here.plan["tiles"]]
    np.testing.assert_array_equal(pooled.labels, here.labels)
    assert max(_uses(pooled).values()) == 1
