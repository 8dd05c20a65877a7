"""The multi-pass collage pipeline as a stream of typed events (ALGORITHM.md sections 1-8).

``iter_events(target, library, params, rng=...)`` yields :data:`Event` values:
stage changes, progress, one :class:`PassDone` per refinement level (that
pass's collage, its error map and an image of the next level's active tiles)
and finally :class:`Finished` with the corrected collage, the label map and
the plan. It never prints and touches no file: the CLI draws progress bars
from the events, the worker publishes them.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Generator, Iterator, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

from . import compositing, metrics, postprocess, refine, seams, tiling, visualise
from .color import rgb_to_yiq
from .events import Event, Finished, PassDone, Progress, StageStarted
from .faces import keep_faces_whole
from .features import edge_maps, salience_map, texture_contrast
from .library import PhotoLibrary
from .matching import (
    COARSE_FACTOR,
    COARSEST_FACTOR,
    FINE_FACTOR,
    Candidate,
    MatchTarget,
    TileJob,
    select_placements,
)
from .parallel import MatchRunner, local_runner
from .params import MIN_LIBRARY_PHOTOS, Params, library_size_problem, use_limit, working_shape
from .plan import PlacedTile, collage_plan

# the events iter_events yields (defined in .events) are part of its interface
__all__ = [
    "Event",
    "Finished",
    "PassDone",
    "Progress",
    "StageStarted",
    "TargetFeatures",
    "features_key",
    "iter_events",
    "prepare_features",
    "run",
    "target_features",
]

#: Texture contrast radius at the matching resolutions (the index uses the same).
TAU_RADIUS = 2
#: Path-cost regions are solved at 1/2 per side: 4x fewer Dijkstra nodes, seams
#: within 2 px of the full-resolution ones (then feathered over several pixels).
SEAM_DOWNSAMPLE = 2


@dataclass
class _State:
    canvas: np.ndarray
    owner: np.ndarray  # (H, W) int32 index into placed, -1 = not yet covered
    strength: np.ndarray  # (H, W) edge strength that steered the feathering
    protected: np.ndarray  # (H, W) bool: faces kept whole by a tile; later levels keep off
    placed: list[PlacedTile] = field(default_factory=list)
    use_counts: dict[int, int] = field(default_factory=dict)

    @classmethod
    def blank(cls, shape: tuple[int, int]) -> _State:
        """An empty collage of ``shape``: black, no pixel covered, nothing placed."""
        return cls(canvas=np.zeros((*shape, 3), np.float32),
                   owner=np.full(shape, -1, dtype=np.int32),
                   strength=np.zeros(shape, np.float32),
                   protected=np.zeros(shape, dtype=bool))


def resize_target(target: np.ndarray, size: int) -> np.ndarray:
    """The target as float32 RGB with its long side ``size`` (INTER_AREA to shrink)."""
    if target.ndim != 3 or target.shape[2] != 3:
        msg = f"target must be an (M, N, 3) RGB image, got shape {target.shape}"
        raise ValueError(msg)
    image = target.astype(np.float32)
    if image.max() > 1.0 + 1e-6:
        image = image / 255.0
    h, w = working_shape(image.shape, size)
    interp = cv2.INTER_AREA if size < max(image.shape[:2]) else cv2.INTER_CUBIC
    return np.clip(cv2.resize(image, (w, h), interpolation=interp), 0.0, 1.0)


def _shrink(image: np.ndarray, factor: int) -> np.ndarray:
    h, w = image.shape[:2]
    shape = (max(1, -(-w // factor)), max(1, -(-h // factor)))
    return cv2.resize(image, shape, interpolation=cv2.INTER_AREA)


def _pass_features(yiq: np.ndarray, factor: int) -> np.ndarray:
    small = _shrink(yiq, factor)
    tau = texture_contrast(small[..., 0], TAU_RADIUS)
    return np.concatenate([small, tau[..., None]], axis=2).astype(np.float32)


def _tile_radii(shape: tuple[int, int], counts: Sequence[int]) -> list[float]:
    area = shape[0] * shape[1]
    return [math.sqrt(area / (math.pi * n)) for n in counts]


def _tile_jobs(tiles: tiling.Tiling, active: np.ndarray, level: int, margin: float,
               shape: tuple[int, int]) -> list[TileJob]:
    """Matching jobs for the active tiles: bounding boxes grown by ``margin``
    times the tile's long side; the mask M is the tile dilated into that margin
    with a soft falloff, so the match stays valid when the seam moves."""
    boxes = tiles.bboxes()
    jobs = []
    for k in active:
        r0, c0, r1, c1 = (int(v) for v in boxes[k])
        grow = max(1, round(margin * max(r1 - r0, c1 - c0)))
        g0, h0 = max(0, r0 - grow), max(0, c0 - grow)
        g1, h1 = min(shape[0], r1 + grow), min(shape[1], c1 + grow)
        inside = (tiles.labels[g0:g1, h0:h1] == k).astype(np.float32)
        sigma = max(0.5, grow / 2.0)
        soft = cv2.GaussianBlur(inside, (0, 0), sigma) * 2.0
        mask = np.clip(np.maximum(inside, soft), 0.0, 1.0)
        jobs.append(TileJob(int(k), level, (g0, h0, g1, h1), mask))
    return jobs


def _exclude_used(jobs: Sequence[TileJob], use_counts: dict[int, int],
                  limit: int) -> list[TileJob]:
    """``jobs`` with the photos already placed ``limit`` times excluded (0: no limit)."""
    used = tuple(sorted(p for p, n in use_counts.items() if limit and n >= limit))
    return [dataclasses.replace(job, exclude=used) for job in jobs] if used else list(jobs)


def _select(jobs: Sequence[TileJob], candidates: list[list[Candidate]],
            neighbours: Sequence[Sequence[int]], context: Sequence[set[int]] | None,
            state: _State, limit: int, runner: MatchRunner, match_target: MatchTarget,
            params: Params) -> Generator[Progress, None, list[Candidate]]:
    """One placement per tile (``select_placements``), at most ``limit`` uses per photo.

    A generator: ``chosen = yield from _select(...)``. Tiles whose candidates are
    all used up are matched again through ``runner`` with those photos excluded,
    in rounds, until every tile has a placement: each round places at least its
    first tile (its candidates were all available when it was matched), and the
    capacity check (:func:`library_size_problem`) guarantees a photo is left.
    """
    chosen: list[Candidate | None] = [None] * len(jobs)
    todo = list(range(len(jobs)))
    done = total = len(jobs)
    while True:
        position = {i: k for k, i in enumerate(todo)}
        # tiles placed in earlier rounds count as placed neighbours (photo ids)
        near = [(set(context[i]) if context is not None else set())
                | {chosen[j].photo for j in neighbours[i] if chosen[j] is not None
                   and j not in position} for i in todo]
        picks = select_placements([candidates[i] for i in todo],
                                  [[position[j] for j in neighbours[i] if j in position]
                                   for i in todo],
                                  penalty=params.repetition_penalty, context=near,
                                  use_counts=state.use_counts, max_uses=limit)
        for i, pick in zip(todo, picks, strict=True):
            chosen[i] = pick
        todo = [i for i in todo if chosen[i] is None]
        if not todo:
            return [c for c in chosen if c is not None]
        retry = _exclude_used([jobs[i] for i in todo], state.use_counts, limit)
        total += len(retry)
        results: list[list[Candidate]] = []
        for part in runner(retry, match_target, params):
            results.extend(part)
            done += len(part)
            yield Progress("matching", done, total, retry[0].level)
        for i, found in zip(todo, results, strict=True):
            candidates[i] = found


def _adjacency(labels: np.ndarray, n: int) -> list[set[int]]:
    """Tiles sharing a boundary, from horizontally and vertically adjacent pixels."""
    pairs = []
    for a, b in ((labels[:, :-1], labels[:, 1:]), (labels[:-1, :], labels[1:, :])):
        differ = a != b
        pairs.append(np.stack([a[differ], b[differ]], axis=1))
    # one int64 code per pair, lexicographic like np.unique(axis=0), several times faster
    codes = np.concatenate(pairs).astype(np.int64) + 1
    unique = np.unique(codes[:, 0] * (n + 1) + codes[:, 1])
    both = np.stack([unique // (n + 1), unique % (n + 1)], axis=1) - 1
    neighbours: list[set[int]] = [set() for _ in range(n)]
    for p, q in both:
        if p >= 0 and q >= 0:
            neighbours[p].add(int(q))
            neighbours[q].add(int(p))
    return neighbours


def _context_photos(state: _State, tiles: tiling.Tiling, active: np.ndarray) -> list[set[int]]:
    """Photos of already composited tiles under or next to each active tile."""
    out = []
    boxes = tiles.bboxes()
    kernel = np.ones((7, 7), np.uint8)
    h, w = state.owner.shape
    for k in active:
        r0, c0, r1, c1 = (int(v) for v in boxes[k])
        r0, c0, r1, c1 = max(0, r0 - 3), max(0, c0 - 3), min(h, r1 + 3), min(w, c1 + 3)
        near = cv2.dilate((tiles.labels[r0:r1, c0:c1] == k).astype(np.uint8), kernel)
        owners = np.unique(state.owner[r0:r1, c0:c1][near.astype(bool)])
        out.append({state.placed[o].photo for o in owners if o >= 0})
    return out


class _Photos:
    """Photo pixels at working resolution, from the index's previews, cached as the
    8-bit pixels they were decoded from (a quarter of the float32 previews' memory,
    issue 15) and made float32 again exactly as decoding makes them."""

    def __init__(self, library: PhotoLibrary) -> None:
        self.library = library
        self.cache: dict[int, np.ndarray] = {}

    def render(self, photo: int, size: tuple[int, int]) -> np.ndarray:
        pixels = self.cache.get(photo)
        if pixels is None:
            # the previews are 8-bit JPEGs decoded as v / 255: the same v, undivided
            pixels = self.cache[photo] = self.library.preview_pixels(photo)
        preview = pixels.astype(np.float32) * np.float32(1.0 / 255.0)
        h, w = size
        interp = cv2.INTER_AREA if h < preview.shape[0] else cv2.INTER_LINEAR
        return cv2.resize(preview, (w, h), interpolation=interp)


def iter_events(
    target: np.ndarray,
    library: PhotoLibrary,
    params: Params,
    *,
    rng: np.random.Generator | int | None = None,
    runner: MatchRunner | None = None,
    features: TargetFeatures | None = None,
) -> Iterator[Event]:
    """Run the whole pipeline, yielding events; see the module docstring.

    Parameters
    ----------
    target : (M, N, 3) ndarray
        RGB target, float in [0, 1] or uint8.
    library : PhotoLibrary
        An opened photo index (``store.Library``).
    params : Params
        Valid by construction (:class:`~worker.engine.params.Params` checks its ranges
        when it is made), so not checked again here.
    rng : Generator, int or None
        Seeds the tilings; a seed reproduces the collage bit for bit.
    runner : MatchRunner, optional
        Runs the matching of a pass (:mod:`worker.engine.parallel`); default: here.
    features : TargetFeatures, optional
        The target's feature maps computed earlier for the same target and the same
        :func:`features_key` parameters (a rerun); checked against the target's size.
    """
    if len(library) < MIN_LIBRARY_PHOTOS:
        msg = (f"the library has {len(library)} photo(s); a collage needs at least "
               f"{MIN_LIBRARY_PHOTOS}: index more photos first")
        raise ValueError(msg)
    problem = library_size_problem(params, target.shape, len(library))
    if problem is not None:
        raise ValueError(problem)
    rng = np.random.default_rng(rng)
    # one generator per level: the tilings are the same whether or not they run elsewhere
    level_rngs = rng.spawn(params.levels)
    runner = runner or local_runner(library)
    lap = _Laps()

    yield StageStarted("features")
    image, counts, features = _working_target(target, params, features)
    lap("features")

    state = _State.blank(image.shape[:2])
    run = _Collage(library, params, runner, runner.executor, image,
                   features, counts, level_rngs, _Photos(library), state, lap)

    yield StageStarted("tiling", 0)
    tiles = _tiling(features.edge[0], counts[0], params, level_rngs[0])
    active = np.arange(tiles.n_tiles)
    lap("tiling")
    for level in range(params.levels):
        next_tiles, next_active = yield from _pass(run, level, tiles, active)
        if next_tiles is None or len(next_active) == 0:
            break
        tiles, active = next_tiles, next_active

    yield StageStarted("postprocess")
    labels, visible = _visible_labels(state.owner)
    uncorrected = state.canvas
    areas = np.bincount(labels.ravel(), minlength=len(visible))
    # the thesis: B_cross on the order of the most prominent tiles, within a factor of 2
    radius = _prominent_radius(areas)
    result = postprocess.postprocess(uncorrected, image, scale=params.correction_scale * radius,
                                     strength=params.post_strength, base_blend=params.base_blend,
                                     detail_amount=params.detail_amount,
                                     keep_contrast=params.keep_contrast,
                                     fill_structure=params.fill_structure,
                                     fine_weight=_fine_weight(labels, radius, params),
                                     shape_repair=params.shape_repair)
    lap("postprocess")
    yield from _finish(run, result, labels, visible)


def _finish(run: _Collage, result: np.ndarray, labels: np.ndarray, visible: np.ndarray
            ) -> Iterator[Event]:
    """The collage's metrics (accuracy of the corrected and the uncorrected collage, chapter
    6 and ALGORITHM.md 7) and its plan (section 8), then :class:`Finished`."""
    state, image = run.state, run.image
    uncorrected = state.canvas
    photo_ids = np.array([state.placed[i].photo for i in visible], dtype=np.int64)
    yield StageStarted("metrics")
    report = metrics.collage_metrics(result, image, labels, photo_ids, uncorrected=uncorrected)
    report["uncorrected"] = metrics.accuracy_at_distance(uncorrected, image)
    run.lap("metrics")
    plan = collage_plan([state.placed[i] for i in visible], labels, run.library, run.params,
                        run.lap.timings, report)
    yield Finished(result, uncorrected, labels, (result - uncorrected).astype(np.float32),
                   state.strength, plan)


class _Laps:
    """Wall-clock seconds per stage, summed over the passes (the plan's ``timings``)."""

    def __init__(self) -> None:
        self.timings: dict[str, float] = {}
        self._clock = time.perf_counter()

    def __call__(self, name: str) -> None:
        now = time.perf_counter()
        self.timings[name] = self.timings.get(name, 0.0) + now - self._clock
        self._clock = now


@dataclass(frozen=True)
class _Collage:
    """What the passes of one :func:`iter_events` run share: its inputs, the working-size
    ``image`` and its features, the tile ``counts`` and tiling generator of each level, the
    photo pixels and the collage ``state`` (mutated by each pass)."""

    library: PhotoLibrary
    params: Params
    runner: MatchRunner
    executor: Executor | None
    image: np.ndarray
    features: TargetFeatures
    counts: Sequence[int]
    level_rngs: Sequence[np.random.Generator]
    photos: _Photos
    state: _State
    lap: _Laps


def _pass(run: _Collage, level: int, tiles: tiling.Tiling, active: np.ndarray
          ) -> Generator[Event, None, tuple[tiling.Tiling | None, np.ndarray]]:
    """One refinement level: match the ``active`` tiles (thesis 4.3-4.4), composite them
    (chapter 5), then tile the next level and activate its worst tiles by the error
    ``E_final`` of eq 4.8 (thesis 4.5). A generator; returns the next level's tiling and
    active tiles (None and none after the last level)."""
    params, state, lap = run.params, run.state, run.lap
    chosen = yield from _match_pass(run, level, tiles, active)
    lap("matching")

    yield StageStarted("compositing", level)
    next_level = level + 1
    pending = None
    if next_level < params.levels and run.executor is not None:
        # independent of this level's collage: tile on the core compositing leaves idle
        pending = run.executor.submit(_tiling, run.features.edge[next_level],
                                      run.counts[next_level], params, run.level_rngs[next_level])
    _composite(state, tiles, active, chosen, level, run.photos, params)
    lap("compositing")

    collage_yiq = rgb_to_yiq(state.canvas)
    if next_level < params.levels:
        yield StageStarted("tiling", next_level)
        next_tiles = (pending.result() if pending is not None else
                      _tiling(run.features.edge[next_level], run.counts[next_level], params,
                              run.level_rngs[next_level]))
        errors = _pass_error(collage_yiq, run.features, next_level, next_tiles.n_tiles, params)
        density = refine.error_density(errors, next_tiles.labels, next_tiles.n_tiles)
        next_active = refine.select_active(density, params.refine_fraction)
        overlay = visualise.active_tiles_overlay(state.canvas, next_tiles.labels, next_active)
        lap("tiling")
    else:
        errors = _pass_error(collage_yiq, run.features, level, tiles.n_tiles, params)
        next_tiles, next_active, overlay = None, np.zeros(0, int), None
    pass_metrics = metrics.accuracy_at_distance(state.canvas, run.image)
    yield PassDone(level, state.canvas.copy(), errors, overlay, tiles.n_tiles, len(active),
                   len(next_active), pass_metrics)
    lap("metrics")
    return next_tiles, next_active


def _match_pass(run: _Collage, level: int, tiles: tiling.Tiling, active: np.ndarray
                ) -> Generator[Event, None, list[Candidate]]:
    """The matching of one level (thesis 4.3-4.4, energy eq 4.1): candidates for every
    active tile through the runner, with progress, then one placement per tile
    (:func:`_select`), photos used up under ``max_uses`` excluded."""
    state, params = run.state, run.params
    yield StageStarted("matching", level)
    limit = use_limit(params, len(state.placed) + len(active), len(run.library))
    jobs = _exclude_used(_tile_jobs(tiles, active, level, params.tile_margin,
                                    run.image.shape[:2]), state.use_counts, limit)
    candidates: list[list[Candidate]] = []
    yield Progress("matching", 0, len(jobs), level)
    for part in run.runner(jobs, run.features.match, params):
        candidates.extend(part)
        yield Progress("matching", len(candidates), len(jobs), level)
    neighbours_all = _adjacency(tiles.labels, tiles.n_tiles)
    local = {int(k): i for i, k in enumerate(active)}
    neighbours = [[local[j] for j in neighbours_all[k] if j in local] for k in active]
    context = _context_photos(state, tiles, active) if level > 0 else None
    return (yield from _select(jobs, candidates, neighbours, context, state, limit,
                               run.runner, run.features.match, params))


def _pass_error(collage_yiq: np.ndarray, features: TargetFeatures, level: int, n_tiles: int,
                params: Params) -> np.ndarray:
    """``E_final = |C - T| * S * F`` (eq 4.8) of a pass against the edge map of ``level``,
    at the structure scale of ``n_tiles`` tiles (:func:`refine.structure_sigma`)."""
    sigma = refine.structure_sigma(features.yiq.shape[:2], n_tiles)
    return refine.error_map(collage_yiq, features.yiq, features.salience, features.edge[level],
                            w_luminance=params.w_luminance, w_chroma=params.w_chroma,
                            structure_sigma=sigma)


@dataclass(frozen=True)
class TargetFeatures:
    """Everything computed once from the target: YIQ (H, W, 3), the edge map F of
    every level (L, H, W), the salience S (H, W) and the matching features."""

    yiq: np.ndarray
    edge: np.ndarray
    salience: np.ndarray
    match: MatchTarget


#: The parameters the target's feature maps depend on (with the target itself).
FEATURE_PARAMS = ("size", "levels", "initial_tiles", "tile_growth", "edge_floor",
                  "salience_floor")


def features_key(target_digest: str, params: Params) -> str:
    """A cache key for the feature maps of a target under ``params`` (section 1)."""
    import hashlib

    values = [target_digest, *(repr(getattr(params, name)) for name in FEATURE_PARAMS)]
    return hashlib.sha256("|".join(values).encode()).hexdigest()


def prepare_features(target: np.ndarray, params: Params) -> TargetFeatures:
    """The feature maps :func:`iter_events` computes first, for caching between runs."""
    return _working_target(target, params, None)[2]


def _working_target(target: np.ndarray, params: Params, features: TargetFeatures | None
                    ) -> tuple[np.ndarray, list[int], TargetFeatures]:
    """The target at working size, the tile count of each level (thesis 4.2, ALGORITHM.md 3)
    and the target's feature maps (chapter 3): ``features`` when they were computed for
    this size and number of levels, else computed here."""
    image = resize_target(target, params.size)
    shape = image.shape[:2]
    counts = tiling.tile_counts(shape, initial_tiles=params.initial_tiles,
                                growth=params.tile_growth, levels=params.levels)
    if features is None or features.yiq.shape[:2] != shape or len(features.edge) != len(counts):
        features = target_features(image, counts, params)
    return image, counts, features


def target_features(image: np.ndarray, counts: Sequence[int], params: Params) -> TargetFeatures:
    """Feature maps of the target (section 1) at the scale of each level's tiles.

    ``F`` is computed at half resolution (edge scale ``r / 12`` for a level whose
    tiles have equivalent radius ``r``) and resized; ``S`` uses the finest
    level's scale. Matching features are Y, I, Q and tau at 1/4 and 1/2 per side.
    """
    shape = image.shape[:2]
    yiq = rgb_to_yiq(image)
    radii = _tile_radii(shape, counts)
    half = _shrink(yiq[..., 0], 2)
    edge_radii = [float(np.clip(r / 12.0, 1.0, 24.0)) for r in radii]
    edge_half = edge_maps(half, edge_radii, floor=params.edge_floor)
    edge_full = np.stack([cv2.resize(e, (shape[1], shape[0]), interpolation=cv2.INTER_LINEAR)
                          for e in edge_half])
    sal_radius = max(2, round(radii[-1] / 16))
    salience = cv2.resize(salience_map(half, sal_radius, floor=params.salience_floor),
                          (shape[1], shape[0]), interpolation=cv2.INTER_LINEAR)
    match = MatchTarget(
        coarse=_pass_features(yiq, COARSE_FACTOR),
        fine=_pass_features(yiq, FINE_FACTOR),
        edge_coarse=np.stack([_shrink(e, COARSE_FACTOR) for e in edge_full]),
        edge_fine=np.stack([_shrink(e, FINE_FACTOR) for e in edge_full]),
        coarsest=_pass_features(yiq, COARSEST_FACTOR),
        edge_coarsest=np.stack([_shrink(e, COARSEST_FACTOR) for e in edge_full]),
    )
    return TargetFeatures(yiq, edge_full, salience, match)


def _tiling(edge: np.ndarray, n: int, params: Params, rng: np.random.Generator) -> tiling.Tiling:
    """Centroidal Voronoi tiling with the edge map as mass: denser where there is
    structure (low F), at most 3x denser, so tiles stay roughly equal (section 3)."""
    density = 0.5 + (1.0 - edge)
    return tiling.centroidal_voronoi(density, n, iterations=params.lloyd_iterations, rng=rng)


def _composite(state: _State, tiles: tiling.Tiling, active: np.ndarray,
               chosen: Sequence[Candidate], level: int, photos: _Photos, params: Params) -> None:
    """Path-cost regions over the chosen photos' edges, then feathered blending (section 5)."""
    shape = state.owner.shape
    images = [photos.render(c.photo, c.size) for c in chosen]
    offsets = [c.offset for c in chosen]
    sites = tiles.sites[active]
    region = np.isin(tiles.labels, active)
    if level > 0:
        region &= ~state.protected
    lookup = np.full(tiles.n_tiles, -1, dtype=np.int32)
    lookup[active] = np.arange(len(active), dtype=np.int32)
    fallback = lookup[tiles.labels]
    radius = max(2.0, math.sqrt(np.mean(tiles.areas()[active]) / math.pi) / 4.0)
    # feathering scales with the tiles: wide seams between large tiles, narrow ones
    # between the small tiles of refinement levels (else they smear into each other)
    widest = max(1.0, min(params.feather, radius))
    radii = (1.0, max(1.0, widest / 3.0), widest)
    proximity = seams.boundary_proximity(tiles.labels, radius=radius)
    # a photo can only win pixels near its own tile: its edge weights count there only
    grow = math.ceil(radius + widest / 2)
    regions = tiles.bboxes()[active] + np.array([-grow, -grow, grow, grow])
    cost = seams.combined_edge_weight(images, offsets, shape, proximity, regions=regions)
    allowed = np.array([(r, c, r + s[0], c + s[1]) for (r, c), s in
                        zip(offsets, (c.size for c in chosen), strict=True)], dtype=np.int64)
    labels = seams.path_cost_labels(sites, cost, allowed=allowed, fallback_labels=fallback,
                                    downsample=SEAM_DOWNSAMPLE,
                                    mask=region if level > 0 else None)
    keep_faces_whole(labels, chosen, photos.library, state.protected,
                     region if level > 0 else None)
    strength = np.clip(cost / max(float(cost.max()), 1e-6), 0.0, 1.0)
    state.canvas = compositing.composite(state.canvas, images, offsets, labels, strength,
                                         radii=radii, mask=region if level > 0 else None,
                                         disagreement=params.seam_contrast)
    base = len(state.placed)
    for c in chosen:
        state.placed.append(PlacedTile(c.photo, level, c.size, c.offset, c.energy))
    inside = labels >= 0
    state.owner[inside] = labels[inside] + base
    state.strength[inside] = strength[inside]


def _visible_labels(owner: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Renumber the owner map to the tiles that are still visible."""
    visible, labels = np.unique(owner, return_inverse=True)
    return labels.reshape(owner.shape).astype(np.int32), visible


def _fine_weight(labels: np.ndarray, radius: float, params: Params) -> np.ndarray | None:
    """``fine_correction`` times :func:`postprocess.fine_weight`, or none when it is 0."""
    if params.fine_correction == 0:
        return None
    return np.float32(params.fine_correction) * postprocess.fine_weight(labels, radius)


def _prominent_radius(areas: np.ndarray) -> float:
    """Equivalent radius of the tile holding the median pixel (the prominent tiles)."""
    order = np.sort(areas)
    cumulative = np.cumsum(order)
    median_area = order[np.searchsorted(cumulative, cumulative[-1] / 2)]
    return max(4.0, math.sqrt(median_area / math.pi))


def run(target: np.ndarray, library: PhotoLibrary, params: Params, **kwargs: Any) -> Finished:
    """Run :func:`iter_events` to the end and return its :class:`Finished` event."""
    for event in iter_events(target, library, params, **kwargs):
        if isinstance(event, Finished):
            return event
    msg = "the pipeline ended without a result"
    raise RuntimeError(msg)
