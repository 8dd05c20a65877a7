"""Hierarchical matching: planted answers, a brute-force reference, repetition control."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from worker.engine.matching import (
    FINE_FACTOR,
    Candidate,
    FeatureCache,
    TileJob,
    _fine_size,
    _pass_window,
    _score_pass,
    library_reduction,
    match_tile,
    select_placements,
)
from worker.engine.params import make_params
from worker.engine.pipeline import target_features
from worker.engine.store import Library


def _photo_index(library: Library, name: str) -> int:
    return library.names.index(name)


def test_score_pass_equals_brute_force_weighted_squared_error(sample_store) -> None:
    library = Library.open(sample_store)
    rng = np.random.default_rng(3)
    target = rng.random((9, 11, 4)).astype(np.float32)
    weight = rng.random((9, 11)).astype(np.float32)
    cw = np.array([1.0, 0.5, 0.5, 0.25], np.float32)
    photos = np.array([0, 3, 5])
    sizes = [(14, 19), (21, 13), (9, 11)]
    cache = FeatureCache(library, cw)
    energy, offsets = _score_pass(cache, photos, sizes, target, weight, 0.0)
    for i, (photo, size) in enumerate(zip(photos, sizes, strict=True)):
        feats = cache.values(int(photo), size)
        rows, cols = size[0] - 9 + 1, size[1] - 11 + 1
        brute = np.array([[(weight[..., None] * cw * (feats[r:r + 9, c:c + 11] - target) ** 2).sum()
                           for c in range(cols)] for r in range(rows)]) / weight.sum()
        assert energy[i] == pytest.approx(brute.min(), rel=1e-3, abs=1e-5)
        assert tuple(offsets[i]) == np.unravel_index(np.argmin(brute), brute.shape)


@pytest.mark.parametrize(("name", "shift"), [("coffee.png", (-18, -30)),
                                             ("chelsea-flip.png", (-6, -44))])
def test_matching_finds_a_planted_photo_at_its_shift(sample_store, name, shift) -> None:
    library = Library.open(sample_store)
    params = make_params({"size": 512, "levels": 1, "reduction_coarse": 0.5,
                          "reduction_fine": 0.2})
    k = _photo_index(library, name)
    bbox = (120, 160, 248, 320)
    shape = (bbox[2] - bbox[0], bbox[3] - bbox[1])
    fine_box = _pass_window(bbox, FINE_FACTOR, (192, 256))
    fine_window = (fine_box[2] - fine_box[0], fine_box[3] - fine_box[1])
    h, w = (v * FINE_FACTOR for v in _fine_size(tuple(library.pyramid_shapes[k, 0]), shape,
                                                params.s_roi, fine_window))
    rng = np.random.default_rng(0)
    target = np.clip(cv2.GaussianBlur(rng.random((384, 512, 3)).astype(np.float32), (0, 0), 9),
                     0, 1)
    row, col = bbox[0] + shift[0], bbox[1] + shift[1]
    target[row:row + h, col:col + w] = cv2.resize(library.preview(k), (w, h),
                                                  interpolation=cv2.INTER_AREA)
    features = target_features(target, [12], params)
    job = TileJob(0, 0, bbox, np.ones(shape, np.float32))
    best = match_tile(job, features.match, library, params)[0]
    assert best.photo == k
    assert best.size == (h, w)
    # within one pixel at 1/4 resolution (two working pixels)
    assert abs(best.offset[0] - row) <= 2 and abs(best.offset[1] - col) <= 2


def test_library_reduction_keeps_photos_whose_histogram_holds_the_tile_mean(sample_store):
    library = Library.open(sample_store)
    params = make_params({})
    dark = library_reduction(library, np.array([0.05, 0.0, 0.0, 0.01]), params, keep=3)
    names = {library.names[i].split("-")[0].split(".")[0] for i in dark}
    # the deep-field photos are almost entirely near-black
    assert "hubble_deep_field" in names
    bright = library_reduction(library, np.array([0.95, 0.0, 0.0, 0.01]), params, keep=3)
    assert set(dark) != set(bright)
    assert len(library_reduction(library, np.zeros(4), params, keep=10**6)) == len(library)


def test_repetition_penalty_spreads_photos_over_neighbours() -> None:
    # every tile's best photo is 7; the second best differs per tile
    candidates = [[Candidate(7, (10, 10), (0, 0), 1.0), Candidate(i, (10, 10), (0, 0), 1.2)]
                  for i in range(4)]
    chain = [[1], [0, 2], [1, 3], [2]]
    free = select_placements(candidates, chain, penalty=0.0)
    assert [c.photo for c in free] == [7, 7, 7, 7]
    spread = select_placements(candidates, chain, penalty=0.5)
    photos = [c.photo for c in spread]
    assert all(a != b for a, b in zip(photos, photos[1:], strict=False))
    assert len(set(photos)) >= 3
    # photos already used nearby by an earlier pass count too
    counts: dict[int, int] = {}
    context = [{7}, set(), set(), set()]
    first = select_placements(candidates[:1], [[]], penalty=0.5, context=context,
                              use_counts=counts)
    assert first[0].photo == 0 and counts == {0: 1}


def test_library_reduction_never_returns_excluded_photos(sample_store) -> None:
    library = Library.open(sample_store)
    params = make_params({})
    dark = np.array([0.05, 0.0, 0.0, 0.01])
    best = library_reduction(library, dark, params, keep=3)
    without = library_reduction(library, dark, params, keep=3, exclude=tuple(best[:2]))
    assert len(without) == 3 and not set(without) & set(best[:2])
    # the best photo not excluded stays in: exclusion removes, it does not reshuffle
    assert best[2] in without
    everything = library_reduction(library, dark, params, keep=10**6, exclude=(0, 5))
    assert sorted(everything) == [i for i in range(len(library)) if i not in (0, 5)]


def test_match_tile_leaves_out_excluded_photos(sample_store) -> None:
    library = Library.open(sample_store)
    params = make_params({"size": 256, "levels": 1, "reduction_fine": 0.2})
    target = cv2.resize(library.preview(_photo_index(library, "coffee.png")), (256, 192),
                        interpolation=cv2.INTER_AREA)
    features = target_features(target, [8], params)
    bbox = (40, 60, 120, 160)
    job = TileJob(0, 0, bbox, np.ones((80, 100), np.float32))
    free = match_tile(job, features.match, library, params)
    banned = tuple(sorted({c.photo for c in free}))
    again = match_tile(TileJob(0, 0, bbox, job.mask, exclude=banned), features.match, library,
                       params)
    assert again and not {c.photo for c in again} & set(banned)
    assert again[0].energy >= free[0].energy
    with pytest.raises(ValueError, match="every photo of the library is excluded"):
        match_tile(TileJob(0, 0, bbox, job.mask, exclude=tuple(range(len(library)))),
                   features.match, library, params)


def test_select_placements_honours_max_uses_and_flags_used_up_tiles() -> None:
    # every tile's two candidates are photos 7 and 8
    candidates = [[Candidate(7, (10, 10), (0, 0), 1.0), Candidate(8, (10, 10), (0, 0), 2.0)]
                  for _ in range(5)]
    counts = {8: 1}
    chosen = select_placements(candidates, [[] for _ in range(5)], penalty=0.0,
                               use_counts=counts, max_uses=2)
    assert [c.photo if c else None for c in chosen] == [7, 7, 8, None, None]
    assert counts == {7: 2, 8: 2}
    # without a limit every tile gets its best candidate
    free = select_placements(candidates, [[] for _ in range(5)], penalty=0.0)
    assert [c.photo for c in free if c] == [7] * 5
