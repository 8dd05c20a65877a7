"""The collage parameters: thesis defaults, ranges, explanations, presets, JSON schema.

One frozen dataclass, :class:`Params`. Every field carries its range, a one-line
technical explanation (the thesis's terms) and, for people, a label and a sentence in
plain words in its metadata; :meth:`Params.validate` checks them all when a
``Params`` is made (so one that exists is valid: the engine does not check it again)
and names the parameter and its range in the error.
The same metadata generates the JSON schema the UI renders (``json_schema``).
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from .tiling import tile_counts

__all__ = ["MIN_LIBRARY_PHOTOS", "PRESETS", "Params", "UnknownPresetError", "json_schema",
           "library_size_problem", "make_params", "planned_tiles", "use_limit",
           "working_shape"]

#: A collage needs at least this many indexed photos.
MIN_LIBRARY_PHOTOS = 2


class UnknownPresetError(ValueError):
    """The preset named is not one of :data:`PRESETS` (the message lists them)."""


def _p(default: float | int, lo: float | int, hi: float | int, doc: str, group: str, *,
       label: str, help: str) -> Any:
    """A field with its range, its technical explanation (``doc``, the thesis's terms),
    its group, and for people a ``label`` and a one-sentence ``help`` in plain words."""
    return field(default=default, metadata={"min": lo, "max": hi, "doc": doc, "group": group,
                                            "label": label, "help": help})


@dataclass(frozen=True)
class Params:
    """Every engine parameter, with the thesis's default values (ALGORITHM.md)."""

    # output
    size: int = _p(1024, 128, 4096, "Long side of the collage in pixels (working resolution).",
                   "output", label="Collage size",
                   help="The long side of the collage in pixels; larger takes longer.")
    # tiling (section 3)
    levels: int = _p(3, 1, 5, "Refinement levels: 1 is a single pass of large tiles.", "tiling",
                     label="Passes",
                     help="The first pass lays large tiles; each further pass redoes the "
                          "worst matched places with smaller ones.")
    initial_tiles: float = _p(10.0, 1.0, 200.0,
                              "Tiles at level 0 for a 640x480 target; scaled by area.", "tiling",
                              label="Tiles in the first pass",
                              help="How many large tiles the first pass lays on a 640×480 "
                                   "picture (more on a larger one): fewer tiles show each "
                                   "photo larger.")
    tile_growth: float = _p(5.0, 2.0, 8.0,
                            "How many times more tiles each level has than the one before.",
                            "tiling", label="More tiles each pass",
                            help="How many times more (and so smaller) tiles each pass has "
                                 "than the one before.")
    lloyd_iterations: int = _p(7, 0, 30, "Lloyd iterations of the centroidal Voronoi tiling.",
                               "tiling", label="Tile evening-out steps",
                               help="How many times the tiles are evened out in size and "
                                    "shape; 0 leaves them irregular.")
    # matching (section 4)
    s_roi: float = _p(1.5, 1.0, 3.0,
                      "Photo size relative to its tile (S_ROI): small keeps more of each "
                      "photo, large gives more positions to choose from.", "matching",
                      label="Photo size under its tile",
                      help="How large each photo is laid under its tile: small shows more "
                           "of the photo, large gives more crops to choose from.")
    w_luminance: float = _p(1.0, 0.0, 4.0, "Weight of luminance (Y) in the match energy.",
                            "matching", label="Importance of brightness",
                            help="How much matching the target's brightness counts when a "
                                 "photo is chosen for a tile.")
    w_chroma: float = _p(0.5, 0.0, 4.0, "Weight of chrominance (I, Q) in the match energy.",
                         "matching", label="Importance of colour",
                         help="How much matching the target's colour counts when a photo is "
                              "chosen for a tile.")
    w_texture: float = _p(0.0, 0.0, 4.0, "Weight of texture contrast in the match energy.",
                          "matching", label="Importance of texture",
                          help="How much matching the target's fine texture counts; 0 "
                               "ignores it.")
    reduction_coarse: float = _p(0.33, 0.01, 1.0,
                                 "Share of the library kept by the histogram pre-selection.",
                                 "matching", label="Photos kept by the quick sort",
                                 help="The share of your photos a quick colour comparison "
                                      "keeps for each tile; lower is faster.")
    reduction_fine: float = _p(0.06, 0.002, 1.0,
                               "Share of the library searched at 1/4 resolution.", "matching",
                               label="Photos compared closely",
                               help="The share of your photos compared closely (at a "
                                    "quarter of full size) for each tile; lower is faster.")
    max_candidates_coarse: int = _p(300, 10, 5000,
                                    "Cap on photos searched at 1/16 resolution per tile.",
                                    "matching", label="Most photos tried roughly",
                                    help="At most this many photos are tried at a rough, "
                                         "small size for each tile.")
    candidate_decay: float = _p(0.5, 0.1, 1.0,
                                "Each refinement level searches this share of the previous "
                                "level's candidate cap (its tiles are smaller).", "matching",
                                label="Fewer photos tried per later pass",
                                help="Each later pass tries this share of the photos the pass "
                                     "before tried per tile (its tiles are smaller).")
    max_candidates_fine: int = _p(40, 2, 1000,
                                  "Cap on photos searched at 1/4 resolution per tile.",
                                  "matching", label="Most photos tried closely",
                                  help="At most this many photos are compared closely for "
                                       "each tile.")
    fine_radius: int = _p(3, 0, 64,
                          "Translations searched at 1/4 resolution around the 1/16 match, in "
                          "pixels there (0: all translations, as in the thesis).", "matching",
                          label="Close search reach",
                          help="How far the close comparison moves a photo around its rough "
                               "position, in pixels at a quarter size; 0 tries every position.")
    tile_margin: float = _p(0.15, 0.0, 0.5,
                            "Tiles are matched this much beyond their bounding box so seams "
                            "can move.", "matching", label="Room for the seams",
                            help="How far beyond its tile each photo is matched, so that the "
                                 "seams between photos can move to fit.")
    centre_bias: float = _p(0.15, 0.0, 2.0,
                            "Preference for the central part of each photo.", "matching",
                            label="Prefer the middle of photos",
                            help="How much the middle of each photo is preferred over its "
                                 "edges.")
    repetition_penalty: float = _p(0.5, 0.0, 4.0,
                                   "Penalty for reusing a photo (more next to its own copy); "
                                   "0 allows free repetition.", "matching",
                                   label="Avoid repeating photos",
                                   help="How strongly a photo already used is avoided, more so "
                                        "next to its own copy; 0 lets photos repeat freely.")
    w_content: float = _p(3.0, 0.0, 8.0,
                          "Preference for crops that keep each photo's subject (its distinctive "
                          "points, salient region and faces) over flat, empty corners.",
                          "matching", label="Keep each photo's subject",
                          help="How strongly crops showing what a photo is of (faces, its "
                               "striking parts) are preferred over its empty corners.")
    w_recognisable: float = _p(6.0, 0.0, 16.0,
                               "Energy factor 1 + w (1 - n / 40) on a placement whose tile shows "
                               "only n < 40 of its photo's stored SIFT keypoints; 0 turns the "
                               "check off.", "matching", label="Keep each photo findable",
                               help="How strongly a tile that shows too little of its photo to "
                                    "be recognised (a flat corner, a patch of fog) is avoided; "
                                    "0 ignores it.")
    face_penalty: float = _p(4.0, 0.0, 16.0,
                             "Penalty for a tile that cuts a face in its photo (faces are kept "
                             "whole or left out); 0 ignores faces.", "matching",
                             label="Keep faces whole",
                             help="How strongly a tile that would cut through a face is "
                                  "avoided; 0 ignores faces.")
    max_uses: int = _p(0, 0, 1000,
                       "Each photo at most this many times in the whole collage (every "
                       "level); 0: no limit.", "matching", label="Most uses of one photo",
                       help="Each photo appears at most this many times in the whole collage; "
                            "0 means no limit.")
    spread_photos: int = _p(0, 0, 1,
                            "1: use as many different photos as possible (each photo at most "
                            "ceil(tiles / photos) times, so none repeats before the tiles "
                            "outnumber the photos); 0: off.", "matching",
                            label="Use as many photos as possible",
                            help="1: no photo repeats until every photo is used; 0: off.")
    # feature maps (section 1)
    edge_floor: float = _p(0.1, 0.0, 0.95, "Minimum weight c of the edge map F.", "features",
                           label="Weight of flat areas",
                           help="How much the target's flat areas count in the match, next "
                                "to its edges (which count fully).")
    salience_floor: float = _p(0.2, 0.0, 1.0, "Minimum of the salience map S.", "features",
                               label="Weight of quiet areas",
                               help="How much the target's unremarkable areas count when the "
                                    "places to redo are chosen, next to its eye-catching ones.")
    # compositing (section 5)
    feather: float = _p(8.0, 0.0, 64.0,
                        "Largest feathering radius in pixels (used in smooth regions).",
                        "compositing", label="Seam softness",
                        help="How far, in pixels, neighbouring photos blend into each other "
                             "in smooth areas.")
    seam_contrast: float = _p(0.06, 0.0, 0.5,
                              "Seams turn crisp where the photos on either side differ by "
                              "about this much in brightness (no ghosted double exposure); "
                              "0 feathers everywhere as the thesis does.", "compositing",
                              label="Crisp seams between unlike photos",
                              help="Where two neighbouring photos differ in brightness by "
                                   "about this much the seam is cut sharp, not blended; 0 "
                                   "blends everywhere.")
    # refinement (section 6)
    refine_fraction: float = _p(0.25, 0.0, 1.0,
                                "Share of the next level's tiles refined (the worst matched).",
                                "refinement", label="Share of tiles redone",
                                help="The share of each further pass's tiles that is laid, "
                                     "where the match is worst.")
    # post-processing (section 7)
    post_strength: float = _p(1.0, 0.0, 1.0,
                              "Colour correction towards the target: 0 none, 1 full.",
                              "postprocess", label="Colour correction strength",
                              help="How far the collage's colours are pulled towards the "
                                   "target: 0 not at all, 1 fully.")
    correction_scale: float = _p(0.5, 0.25, 2.0,
                                 "Scale of the colour correction relative to the most "
                                 "prominent tiles: smaller reads better from afar.",
                                 "postprocess", label="Colour correction grain",
                                 help="How fine the colour correction is next to the largest "
                                      "tiles: finer reads better from afar.")
    base_blend: float = _p(0.67, 0.0, 1.0,
                           "Weight of the new (target) base against the collage's own base.",
                           "postprocess", label="Target's share of the broad colours",
                           help="How much of the target's broad colours replaces the "
                                "collage's own.")
    detail_amount: float = _p(0.5, 0.0, 2.0,
                              "Detail enhancement: target detail bent into the photos' texture.",
                              "postprocess", label="Target detail added",
                              help="How much of the target's fine detail is worked into the "
                                   "photos.")
    keep_contrast: float = _p(0.0, 0.0, 1.0,
                              "Share of each photo's own shapes (their contrast) the colour "
                              "correction keeps: 0 replaces them with the target's, as the "
                              "thesis does; 1 only bends the photo's colours.", "postprocess",
                              label="Keep the photos' own contrast",
                              help="How much of each photo's own light and shade the colour "
                                   "correction keeps: 0 takes the target's, 1 only shifts "
                                   "the colours.")
    fill_structure: float = _p(0.0, 0.0, 1.0,
                               "Share of the target's strong sub-tile shapes (dark outlines, "
                               "thin lines) the colour correction draws into the photos' "
                               "shading where the tiles lack them; 0 never.", "postprocess",
                               label="Draw the target's outlines",
                               help="How much of the target's strong outlines and thin lines "
                                    "the colour correction shades into the photos where no "
                                    "tile draws them: 0 never, 1 fully.")
    fine_correction: float = _p(1.0, 0.0, 1.0,
                                "Share of the colour correction that tiles smaller than the "
                                "prominent ones take at their own scale (down to a third of "
                                "the prominent tiles' radius); 0 corrects every tile at the "
                                "prominent scale, as the thesis does.", "postprocess",
                                label="Correct small tiles at their own size",
                                help="How closely the small tiles follow the target's colours "
                                     "at their own size: 0 all tiles alike, 1 fully.")
    shape_repair: float = _p(0.0, 0.0, 1.0,
                             "Share of the colour correction remade at half its scale, with "
                             "the whole new base, where the corrected collage still misses "
                             "the target's shapes below the tiles' size (a dark flipper, an "
                             "eye); 0 never, as the thesis does.", "postprocess",
                             label="Fill in shapes the tiles miss",
                             help="Where the corrected collage still lacks a shape of the "
                                  "target smaller than its tiles, the colours there follow "
                                  "the target more closely: 0 never, 1 fully.")

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> Params:
        """Raise ``ValueError`` naming the first parameter out of its range (run when a
        ``Params`` is made)."""
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            lo, hi = f.metadata["min"], f.metadata["max"]
            if isinstance(value, bool) or not isinstance(value, int | float):
                msg = f"parameter {f.name!r} must be a number in [{lo}, {hi}], got {value!r}"
                raise ValueError(msg)
            if f.type in ("int", int) and int(value) != value:
                msg = f"parameter {f.name!r} must be a whole number in [{lo}, {hi}], got {value!r}"
                raise ValueError(msg)
            if not lo <= value <= hi:
                msg = f"parameter {f.name!r} = {value} is out of range [{lo}, {hi}]"
                raise ValueError(msg)
        if self.reduction_fine > self.reduction_coarse:
            msg = (f"parameter 'reduction_fine' = {self.reduction_fine} must not exceed "
                   f"'reduction_coarse' = {self.reduction_coarse}")
            raise ValueError(msg)
        return self

    def replace(self, **changes: Any) -> Params:
        """A validated copy with ``changes`` applied (unknown names are an error)."""
        return make_params(dataclasses.asdict(self) | changes)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


PRESETS: dict[str, dict[str, Any]] = {
    # few, large tiles; most of each photo kept; gentle correction
    # (its few large tiles are recognised without the keypoint check: 95% of the dev set's
    # area without it; with it 98% but 0.2 dB past the accuracy budget; README, issue 14;
    # the shape repair would add 1.0 dB but take a rocket tile: 94.5%, at 0.5 as at 1)
    "discernible": {"initial_tiles": 7.0, "s_roi": 1.3, "levels": 2, "refine_fraction": 0.12,
                    "post_strength": 0.8, "detail_amount": 0.3, "w_content": 6.0,
                    "keep_contrast": 0.3, "w_recognisable": 0.0},
    # the refinement's structure error wins accuracy back: fewer, larger refinement tiles
    # and the content term spend it on photos people recognise (README, issue 14); small
    # tiles corrected at their own size would cost 1.4 points of discernibility for 0.14 dB;
    # the shape repair adds 0.71 dB at the same discernible area (sixth round)
    "balanced": {"w_content": 6.0, "refine_fraction": 0.16, "keep_contrast": 0.5,
                 "fine_correction": 0.0, "shape_repair": 1.0},
    # more tiles, more positions to choose from, more refinement
    "accurate": {"initial_tiles": 14.0, "s_roi": 2.0, "levels": 3, "refine_fraction": 0.25,
                 "tile_growth": 5.0, "detail_amount": 0.7, "w_content": 4.0,
                 "keep_contrast": 0.25, "shape_repair": 1.0},
}


def _coerce(name: str, value: Any, annotation: Any) -> Any:
    if isinstance(value, str):
        try:
            value = json.loads(value)
        except json.JSONDecodeError:
            msg = f"parameter {name!r} must be a number, got {value!r}"
            raise ValueError(msg) from None
    if annotation in ("float", float) and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    return value


def make_params(values: Mapping[str, Any] | None = None, *, preset: str = "balanced") -> Params:
    """Build validated :class:`Params` from a preset plus overrides (strings are parsed).

    Unknown names and out-of-range values raise ``ValueError`` before any work.
    """
    if preset not in PRESETS:
        msg = f"unknown preset {preset!r}; choose one of {', '.join(PRESETS)}"
        raise UnknownPresetError(msg)
    fields = {f.name: f for f in dataclasses.fields(Params)}
    merged: dict[str, Any] = dict(PRESETS[preset])
    for name, value in (values or {}).items():
        if name not in fields:
            msg = f"unknown parameter {name!r}; known: {', '.join(sorted(fields))}"
            raise ValueError(msg)
        merged[name] = _coerce(name, value, fields[name].type)
    return Params(**merged)


def working_shape(target_shape: Sequence[int], size: int) -> tuple[int, int]:
    """(H, W) of a target of ``target_shape`` (H, W, ...) at the working size: its long
    side scaled to ``size``, aspect kept (what the pipeline resizes the target to)."""
    if len(target_shape) < 2 or min(int(target_shape[0]), int(target_shape[1])) < 1:
        msg = f"target shape must be positive (H, W), got {tuple(target_shape)}"
        raise ValueError(msg)
    h, w = int(target_shape[0]), int(target_shape[1])
    scale = size / max(h, w)
    return max(1, round(h * scale)), max(1, round(w * scale))


def planned_tiles(params: Params, target_shape: Sequence[int]) -> int:
    """Upper bound of the tiles a collage of a ``target_shape`` target places.

    Level 0 places all of its tiles (:func:`~worker.engine.tiling.tile_counts`, the
    tiling's own count), every next level at most ``floor(refine_fraction * count)``
    (the refined share). Tiles later hidden by finer ones are counted: they are
    placements, and ``max_uses`` counts placements.
    """
    counts = tile_counts(working_shape(target_shape, params.size),
                         initial_tiles=params.initial_tiles, growth=params.tile_growth,
                         levels=params.levels)
    return counts[0] + sum(math.floor(params.refine_fraction * n + 1e-9) for n in counts[1:])


def use_limit(params: Params, tiles: int, n_photos: int) -> int:
    """How many times one photo may be placed when ``tiles`` tiles are placed from
    ``n_photos`` photos: ``max_uses``, or with ``spread_photos`` the fewest uses that
    still cover the tiles, ``ceil(tiles / n_photos)`` (and no more than
    ``max_uses``); 0 means no limit."""
    if not params.spread_photos:
        return params.max_uses
    spread = max(1, math.ceil(tiles / max(n_photos, 1)))
    return min(spread, params.max_uses) if params.max_uses else spread


def library_size_problem(params: Params, target_shape: Sequence[int], n_photos: int) -> str | None:
    """Why ``n_photos`` photos cannot make this collage under ``max_uses``, or None.

    Called before any work (the pipeline, the CLI, the service at job creation) with
    the target's (H, W) as uploaded. The message says what would make it fit: more
    photos, more uses per photo, or fewer tiles.
    """
    if not params.max_uses:
        return None
    tiles = planned_tiles(params, target_shape)
    if n_photos * params.max_uses >= tiles:
        return None
    needed = math.ceil(tiles / params.max_uses)
    uses = math.ceil(tiles / max(n_photos, 1))
    times = "1 time" if uses == 1 else f"{uses} times"
    fewer = _fitting_initial_tiles(params, target_shape, n_photos * params.max_uses)
    ask = (f"ask for fewer tiles (initial_tiles at most {fewer:g})" if fewer is not None
           else "ask for fewer tiles (levels, refine_fraction)")
    return (f"max_uses = {params.max_uses} needs at least {needed} photos for {tiles} tiles; "
            f"this library has {n_photos}. Add {needed - n_photos} photos, allow each photo "
            f"{times} (max_uses = {uses}), or {ask}.")


def _fitting_initial_tiles(params: Params, target_shape: Sequence[int],
                           capacity: int) -> float | None:
    """The largest ``initial_tiles`` (a multiple of 0.5, at least the minimum) whose
    :func:`planned_tiles` fit in ``capacity``, or None (the tile count grows with it)."""
    lowest = Params.__dataclass_fields__["initial_tiles"].metadata["min"]
    lo, hi = math.ceil(2 * lowest), math.floor(2 * params.initial_tiles)

    def fits(halves: int) -> bool:
        trial = dataclasses.replace(params, initial_tiles=halves / 2)
        return planned_tiles(trial, target_shape) <= capacity

    if lo > hi or not fits(lo):
        return None
    while lo < hi:
        mid = (lo + hi + 1) // 2
        lo, hi = (mid, hi) if fits(mid) else (lo, mid - 1)
    return lo / 2


def json_schema() -> dict[str, Any]:
    """JSON schema of :class:`Params` with defaults, ranges, explanations and presets."""
    properties: dict[str, Any] = {}
    defaults = Params()
    for f in dataclasses.fields(Params):
        kind = "integer" if f.type in ("int", int) else "number"
        properties[f.name] = {
            "type": kind,
            "default": getattr(defaults, f.name),
            "minimum": f.metadata["min"],
            "maximum": f.metadata["max"],
            "title": f.metadata["label"],
            "description": f.metadata["doc"],
            "x-help": f.metadata["help"],
            "x-group": f.metadata["group"],
        }
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": "Photocollage parameters",
        "type": "object",
        "additionalProperties": False,
        "properties": properties,
        "x-presets": {name: make_params(preset=name).to_dict() for name in PRESETS},
    }
