"""Quality of our collages against honest baselines on the same targets and photo store.

Run on demand, never by the tests::

    python bench/bench_quality.py [--photos DIR] [--targets DIR] [--quick] [--json] [--out DIR]

For every dev target (1024 px on the long side) and preset (discernible, balanced,
accurate), seed 0, the whole dev library (``bench/.cache/store-dev/``):

- ours: ``worker.engine.pipeline.run``, the corrected result and the uncorrected collage
  (post-processing strength 0);
- a classical grid photomosaic (``bench/baselines.py``) with as many square cells as our
  collage has tiles, and with 10x as many;
- the same two grids with a 30% target overlay (``0.7 * mosaic + 0.3 * target``);
- once per target, a grid of 32 px cells (to set our grid beside Metapixel's 22.1 dB).

Every system is scored with ``worker.engine.metrics``: PSNR-Y at 1/2/4% of the diagonal,
CIEDE2000 at 2%, tile statistics, and the per-tile correlation of the output's detail with
the photos' own (for a grid: labels = the cell map, the photos' own = the plain mosaic).
Ours also by the discernibility measure (``worker.engine.discernibility``: the share of
the area in tiles whose photo SIFT finds again in the print at 3x, level 0 apart), of the
corrected and of the uncorrected collage.
Writes ``quality.json``, ``quality.md``, ``quality_scatter.png`` and ``quality_sheet.png``
to ``--out`` (default ``bench/report``). ``--quick``: 1 target, balanced only, 512 px, no
warm-up (the aims are set at 1024 px: a quick run checks the script, not the aims).
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
import traceback
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from baselines import (
    OVERLAY_ALPHA,
    Mosaic,
    cell_side_for_count,
    grid_mosaic,
    nearest_repeat_cells,
    overlay,
    photo_squares,
)
from bench_collage import (
    CACHE,
    PRESETS,
    QUICK_SIZE,
    SEED,
    SIZE,
    SPEED_TARGET,
    WORKERS,
    area_weighted_median,
    ensure_store,
    thumb,
)
from charts import FONT, GREY, INK, dashed, marker
from common import (
    code_line,
    code_version,
    contact_sheet,
    dev_inputs,
    dev_parser,
    emit,
    log,
    machine_line,
    report_header,
    write_json,
)

from worker.engine import pipeline
from worker.engine.discernibility import measure_collage
from worker.engine.index import find_images
from worker.engine.io import read_image, write_png
from worker.engine.metrics import (
    accuracy_at_distance,
    detail_correlation,
    detail_retention,
    tile_statistics,
)
from worker.engine.parallel import executor_runner, process_pool
from worker.engine.params import make_params
from worker.engine.store import Library

TEN_X = 10
GRID_32 = 32
#: The aims of issue #8, against ../shared/data/dev/README.md (Metapixel, 32 px cells).
REFERENCE_PSNR = 22.1
AIM_CELLS = 40.0
AIM_GAIN_DB = 3.0
AIM_DETAIL = 0.8

OURS, OURS_RAW = "ours", "ours, uncorrected"
GRID, GRID_10 = "grid, same count", "grid, 10x count"
OVER, OVER_10 = "grid + 30% overlay, same count", "grid + 30% overlay, 10x count"
GRID_REF = "grid, 32 px cells"
SYSTEMS = (OURS, OURS_RAW, GRID, GRID_10, OVER, OVER_10, GRID_REF)
ANY_PRESET = "-"  # the 32 px grid does not depend on the preset


# --------------------------------------------------------------------------- measuring


def nearest_repeat(tiles: Mapping[str, Any], grid: Mosaic | None) -> tuple[Any, Any]:
    """(px, tile units) between the two closest tiles showing the same photo, or Nones.

    Ours: the distance between the tiles' centroids (``tile_statistics``) and that over the
    side of the median tile (the square root of its area). A grid: the distance in cells
    on the grid's cell map (1 = side by side) and that times the cell side."""
    if grid is not None:
        cells = nearest_repeat_cells(grid)
        return (None, None) if cells is None else (cells * grid.side, cells)
    px = tiles["nearest_repeat_px"]
    return (None, None) if px is None else (px, px / math.sqrt(tiles["area_px"]["median"]))


def score(
    image: np.ndarray,
    target: np.ndarray,
    labels: np.ndarray,
    photo_ids: np.ndarray,
    own: np.ndarray,
    grid: Mosaic | None = None,
) -> dict[str, Any]:
    """Every measure of one output; ``own`` is each tile's photo as placed (the detail
    reference of :func:`detail_correlation`); ``grid``: the mosaic, when the output is a
    grid (for :func:`nearest_repeat`)."""
    acc = accuracy_at_distance(image, target)
    tiles = tile_statistics(labels, photo_ids)
    correlation = detail_correlation(image, own, labels)
    correlation = correlation[np.isfinite(correlation)]
    retention = detail_retention(image, own, labels)
    areas = np.bincount(labels.ravel(), minlength=retention.size).astype(np.float64)
    kept = np.isfinite(retention)
    weighted = area_weighted_median(labels)
    nearest_px, nearest_tiles = nearest_repeat(tiles, grid)
    return {
        "psnr_y_1pct": acc["psnr_y"]["0.01"],
        "psnr_y_2pct": acc["psnr_y"]["0.02"],
        "psnr_y_4pct": acc["psnr_y"]["0.04"],
        "ciede2000_2pct": acc["ciede2000_2pct"],
        "tile_count": tiles["tile_count"],
        "median_area_cells": tiles["median_area_cells"],
        "weighted_median_area_cells": weighted / (32 * 32),
        "distinct_photos": tiles["distinct_photos"],
        "repeats": tiles["repeats"],
        "nearest_repeat_px": nearest_px,
        "nearest_repeat_tiles": nearest_tiles,
        "detail_correlation_median": float(np.median(correlation)),
        "detail_correlation_p10": float(np.percentile(correlation, 10)),
        # share of each photo's detail amplitude kept at screen size, area-weighted
        "detail_retention": float(np.sum(np.minimum(retention[kept], 1.0) * areas[kept])
                                  / areas[kept].sum()),
    }


def ours(target, library, preset, runner, size: int = SIZE) -> tuple[pipeline.Finished, float]:
    params = make_params({"size": size}, preset=preset)
    start = time.perf_counter()
    done = pipeline.run(target, library, params, rng=SEED, runner=runner)
    return done, time.perf_counter() - start


def discernibility(done: pipeline.Finished, library: Library,
                   rows: Mapping[str, dict[str, Any]]) -> None:
    """Add the discernibility measure to our rows (``corrected``, ``uncorrected``)."""
    measured = measure_collage(done.plan, done.labels, done.correction, done.strength, library)
    for name, row in rows.items():
        shares = measured.metrics[name]
        row.update(discernible_area=shares["area_share"], discernible_tiles=shares["tile_share"],
                   discernible_area_level0=shares["levels"]["0"]["area_share"],
                   measure_s=measured.seconds["total"])


def grid_rows(target, squares, side: int, label: str) -> tuple[dict[str, Any], Any, Any]:
    """The plain grid and the overlaid grid at ``side`` px cells: their rows and images."""
    start = time.perf_counter()
    mosaic = grid_mosaic(target, squares, side=side)
    wall = time.perf_counter() - start
    plain = score(mosaic.image, target, mosaic.labels, mosaic.photo_ids, mosaic.image, mosaic)
    plain.update(cell_side_px=side, wall_s=wall)
    start = time.perf_counter()
    blended = overlay(mosaic.image, target, OVERLAY_ALPHA)
    wall_blend = wall + time.perf_counter() - start
    over = score(blended, target, mosaic.labels, mosaic.photo_ids, mosaic.image, mosaic)
    over.update(cell_side_px=side, wall_s=wall_blend)
    log(
        f"    {label}: {side} px cells, {plain['tile_count']} cells, PSNR-Y 2% "
        f"{plain['psnr_y_2pct']:.1f} dB, +overlay {over['psnr_y_2pct']:.1f} dB "
        f"(detail {over['detail_correlation_median']:.3f})"
    )
    return {"plain": plain, "overlay": over}, mosaic.image, blended


def bench(photos: Path, targets: Mapping[str, Path], presets, names, *, size: int = SIZE,
          warmup: bool = True) -> dict[str, Any]:
    log(f"[quality] indexing the dev library into {CACHE / 'store-dev'} ...")
    info = ensure_store(find_images(photos), CACHE / "store-dev")
    library = Library.open(info["store"])
    start = time.perf_counter()
    squares = photo_squares(library)
    log(f"  {len(squares)} photo squares and Lab means in {time.perf_counter() - start:.1f} s")
    out: dict[str, Any] = {
        "library": info,
        "size": size,
        "warmup": warmup,
        "seed": SEED,
        "processes": WORKERS,
        "overlay_alpha": OVERLAY_ALPHA,
        "presets": list(presets),
        "targets": list(names),
        "rows": {},
        "errors": {},
    }
    sheet: list[tuple[str, list[np.ndarray]]] = []
    box = (300, 400)
    pool = process_pool(WORKERS, preload=["worker.engine.pipeline"])
    try:
        runner = executor_runner(pool, str(library.root))
        if warmup:
            ours(read_image(targets[names[0]]), library, "discernible", runner, size)
        for name in names:
            target = pipeline.resize_target(read_image(targets[name]), size)
            ref, _, _ = grid_rows(target, squares, GRID_32, "32 px grid")
            out["rows"][f"{name}/{ANY_PRESET}/{GRID_REF}"] = ref["plain"]
            for preset in presets:
                key = f"{name}/{preset}"
                try:
                    done, wall = ours(target, library, preset, runner, size)
                except Exception as exc:
                    log(traceback.format_exc())
                    out["errors"][key] = f"{type(exc).__name__}: {exc}"
                    continue
                ids = np.array(
                    [library.index_of(t["photo"]["sha256"]) for t in done.plan["tiles"]],
                    np.int64,
                )
                row = score(done.result, target, done.labels, ids, done.uncorrected)
                raw = score(done.uncorrected, target, done.labels, ids, done.uncorrected)
                row["wall_s"] = raw["wall_s"] = wall
                discernibility(done, library, {"corrected": row, "uncorrected": raw})
                out["rows"][f"{key}/{OURS}"] = row
                out["rows"][f"{key}/{OURS_RAW}"] = raw
                log(
                    f"  {key}: {wall:.1f} s, {row['tile_count']} tiles, PSNR-Y 2% "
                    f"{raw['psnr_y_2pct']:.1f} -> {row['psnr_y_2pct']:.1f} dB, "
                    f"detail {row['detail_correlation_median']:.3f}"
                )
                count = row["tile_count"]
                same, mosaic, blended = grid_rows(
                    target, squares, cell_side_for_count(target.shape[:2], count), "same count"
                )
                ten, mosaic_10, _ = grid_rows(
                    target,
                    squares,
                    cell_side_for_count(target.shape[:2], TEN_X * count),
                    "10x count",
                )
                out["rows"][f"{key}/{GRID}"] = same["plain"]
                out["rows"][f"{key}/{OVER}"] = same["overlay"]
                out["rows"][f"{key}/{GRID_10}"] = ten["plain"]
                out["rows"][f"{key}/{OVER_10}"] = ten["overlay"]
                if preset == "balanced":
                    images = [target, done.result, mosaic, mosaic_10, blended]
                    sheet.append((name, [thumb(im, box) for im in images]))
                del done
    finally:
        pool.shutdown()
    out["means"] = means(out["rows"], [*presets, ANY_PRESET])
    out["sheet"] = sheet
    return out


def _mean(values: Sequence[float | None]) -> float | None:
    """The mean of the values that are not None (None if there are none)."""
    present = [v for v in values if v is not None]
    return statistics.fmean(present) if present else None


def means(rows: Mapping[str, Mapping[str, Any]], presets: Sequence[str]) -> dict[str, Any]:
    """Means over the targets per preset and system: ``{preset: {system: {...}}}``; a
    measure that is None for a target (no repeat) is left out of its mean."""
    out: dict[str, Any] = {}
    for preset in presets:
        for system in SYSTEMS:
            chosen = [r for k, r in rows.items() if k.split("/")[1:] == [preset, system]]
            if not chosen:
                continue
            mean = {k: _mean([r[k] for r in chosen]) for k in chosen[0]}
            mean["targets"] = len(chosen)
            mean["targets_with_repeats"] = sum(r["nearest_repeat_px"] is not None for r in chosen)
            out.setdefault(preset, {})[system] = mean
    return out


# --------------------------------------------------------------------------- pictures

#: RGB per system; presets are told apart by the marker.
COLOURS = {
    OURS: (214, 39, 40),
    OURS_RAW: (255, 140, 90),
    GRID: (31, 119, 180),
    GRID_10: (120, 180, 230),
    OVER: (44, 160, 44),
    OVER_10: (150, 215, 140),
    GRID_REF: (110, 110, 110),
}
MARKERS = {"discernible": "circle", "balanced": "square", "accurate": "triangle", "-": "diamond"}


def render_scatter(means_: Mapping[str, Mapping[str, Any]], size: int = SIZE) -> np.ndarray:
    """x = median tile area in 32 px cells (log), y = PSNR-Y at 2%: one point per system and
    preset (means over the targets), the 22.1 dB reference and the 40-cell aim dashed."""
    points = [
        (preset, system, m["median_area_cells"], m["psnr_y_2pct"])
        for preset, systems in means_.items()
        for system, m in systems.items()
    ]
    width, height = 1100, 720
    left, right, top, bottom = 80, 330, 50, 70
    canvas = np.full((height, width, 3), 255, np.uint8)
    hollow = [
        (preset, system, m["weighted_median_area_cells"], m["psnr_y_2pct"])
        for preset, systems in means_.items()
        for system, m in systems.items()
        if system in (OURS, OURS_RAW)
    ]
    xs = [math.log10(max(p[2], 1e-3)) for p in points + hollow] + [math.log10(AIM_CELLS)]
    ys = [p[3] for p in points] + [REFERENCE_PSNR]
    x_lo, x_hi = math.floor((min(xs) - 0.1) * 4) / 4, math.ceil(max(xs) * 2) / 2 + 0.25
    y_lo, y_hi = math.floor(min(ys) / 2) * 2 - 1, math.ceil(max(ys) / 2) * 2 + 1

    def to_px(cells: float, db: float) -> tuple[int, int]:
        fx = (math.log10(max(cells, 1e-3)) - x_lo) / (x_hi - x_lo)
        fy = (db - y_lo) / (y_hi - y_lo)
        return (
            round(left + fx * (width - left - right)),
            round(height - bottom - fy * (height - top - bottom)),
        )

    x0, y0 = to_px(10**x_lo, y_lo)
    x1, y1 = to_px(10**x_hi, y_hi)
    # grid lines and ticks: every 2 dB; 1, 2, 5 x 10^k cells
    for db in range(int(y_lo), int(y_hi) + 1):
        if db % 2:
            continue
        _, y = to_px(1.0, db)
        cv2.line(canvas, (x0, y), (x1, y), (232, 232, 232), 1)
        cv2.putText(canvas, f"{db}", (x0 - 34, y + 5), FONT, 0.45, INK, 1, cv2.LINE_AA)
    for k in range(math.floor(x_lo), math.ceil(x_hi) + 1):
        for m in (1, 2, 5):
            value = m * 10.0**k
            if not x_lo <= math.log10(value) <= x_hi:
                continue
            x, _ = to_px(value, y_lo)
            cv2.line(canvas, (x, y0), (x, y1), (232, 232, 232) if m == 1 else (245, 245, 245), 1)
            cv2.line(canvas, (x, y0), (x, y0 + (6 if m == 1 else 3)), INK, 1)
            text = f"{value:g}"
            cv2.putText(canvas, text, (x - 4 * len(text), y0 + 22), FONT, 0.45, INK, 1, cv2.LINE_AA)
    cv2.rectangle(canvas, (x0, y1), (x1, y0), INK, 1)
    # the aim: above 22.1 dB and right of 40 cells
    ax, ay = to_px(AIM_CELLS, REFERENCE_PSNR)
    shade = canvas.copy()
    cv2.rectangle(shade, (ax, y1), (x1, ay), (200, 235, 200), -1)
    canvas[:] = cv2.addWeighted(shade, 0.35, canvas, 0.65, 0)
    dashed(canvas, (x0, ay), (x1, ay), GREY)
    dashed(canvas, (ax, y0), (ax, y1), GREY)
    cv2.putText(
        canvas, "Metapixel 32 px grid, 22.1 dB", (x0 + 6, ay - 6), FONT, 0.42, GREY, 1, cv2.LINE_AA
    )
    cv2.putText(canvas, "aim: 40 cells", (ax + 4, y1 + 16), FONT, 0.42, GREY, 1, cv2.LINE_AA)
    # ours at the area-weighted median too: hollow, joined to the median by count
    for (preset, system, cells, db), (_, _, by_count, _) in zip(
        hollow, [p for p in points if p[1] in (OURS, OURS_RAW)], strict=True
    ):
        centre = to_px(cells, db)
        dashed(canvas, to_px(by_count, db), centre, COLOURS[system], 4)
        marker(canvas, centre, MARKERS.get(preset, "diamond"), (255, 255, 255))
        cv2.putText(
            canvas, preset[0], (centre[0] + 9, centre[1] - 6), FONT, 0.45, INK, 1, cv2.LINE_AA
        )
    # the points, each labelled with its preset's initial
    for preset, system, cells, db in points:
        centre = to_px(cells, db)
        marker(canvas, centre, MARKERS.get(preset, "diamond"), COLOURS[system])
        if preset != ANY_PRESET:
            cv2.putText(
                canvas, preset[0], (centre[0] + 9, centre[1] - 6), FONT, 0.45, INK, 1, cv2.LINE_AA
            )
    # axes titles and legend
    cv2.putText(
        canvas,
        "median tile area (32 x 32 px cells, log scale)",
        ((x0 + x1) // 2 - 190, height - 22),
        FONT,
        0.55,
        INK,
        1,
        cv2.LINE_AA,
    )
    title = np.full((24, 300, 3), 255, np.uint8)
    cv2.putText(title, "PSNR-Y at 2% blur (dB)", (4, 17), FONT, 0.55, INK, 1, cv2.LINE_AA)
    rotated = cv2.rotate(title, cv2.ROTATE_90_COUNTERCLOCKWISE)
    top_y = (y0 + y1) // 2 - 150
    canvas[top_y : top_y + 300, 8:32] = rotated
    cv2.putText(
        canvas,
        f"Quality vs tile size: means over the targets, {size} px, seed {SEED}",
        (x0, 30),
        FONT,
        0.6,
        INK,
        1,
        cv2.LINE_AA,
    )
    lx, ly = width - right + 20, top + 10
    for system in SYSTEMS:
        if not any(p[1] == system for p in points):
            continue
        marker(canvas, (lx + 8, ly), "circle", COLOURS[system], 6)
        cv2.putText(canvas, system, (lx + 22, ly + 5), FONT, 0.42, INK, 1, cv2.LINE_AA)
        ly += 24
    ly += 12
    for preset, shape in MARKERS.items():
        if not any(p[0] == preset for p in points):
            continue
        marker(canvas, (lx + 8, ly), shape, (255, 255, 255), 6)
        text = "32 px grid (any preset)" if preset == ANY_PRESET else f"{preset} ({preset[0]})"
        cv2.putText(canvas, text, (lx + 22, ly + 5), FONT, 0.42, INK, 1, cv2.LINE_AA)
        ly += 24
    ly += 12
    for text in ("hollow: ours at the area-weighted", "median tile (x), same PSNR"):
        cv2.putText(canvas, text, (lx, ly + 5), FONT, 0.42, INK, 1, cv2.LINE_AA)
        ly += 20
    return canvas


SHEET_COLUMNS = (
    "target",
    "ours (balanced)",
    "grid, same count",
    "grid, 10x count",
    "grid + 30% overlay, same",
)


def render_sheet(rows: list[tuple[str, list[np.ndarray]]], size: int = SIZE) -> np.ndarray:
    """A row per target: target | ours | grid | grid 10x | grid + overlay (RGB uint8)."""
    return contact_sheet(rows, SHEET_COLUMNS,
                         f"balanced, {size} px, seed {SEED}; grids at the collage's tile count")


# --------------------------------------------------------------------------- report


def _f(value: float | None, spec: str = ".1f") -> str:
    return "-" if value is None else format(value, spec)


_HEAD = (
    "| preset | system | PSNR-Y 1% | PSNR-Y 2% | PSNR-Y 4% | CIEDE2000 2% | tiles | "
    "median tile (32 px cells): by count / area-weighted | distinct photos | repeats | "
    "nearest repeat: px (tiles) | detail corr. (median) | detail kept | discernible: area / "
    "level-0 area / tiles |",
    "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
)


def _pct(value: float | None) -> str:
    return "-" if value is None else f"{value:.0%}"


def _table(means_: Mapping[str, Mapping[str, Any]]) -> list[str]:
    lines = list(_HEAD)
    for preset, systems in means_.items():
        for system, m in systems.items():
            lines.append(
                f"| {preset} | {system} | {_f(m['psnr_y_1pct'])} | {_f(m['psnr_y_2pct'])} | "
                f"{_f(m['psnr_y_4pct'])} | {_f(m['ciede2000_2pct'])} | "
                f"{_f(m['tile_count'], '.0f')} | {_f(m['median_area_cells'], '.2f')} / "
                f"{_f(m['weighted_median_area_cells'], '.1f')} | "
                f"{_f(m['distinct_photos'], '.0f')} | {_f(m['repeats'], '.0f')} | "
                f"{_f(m['nearest_repeat_px'], '.0f')} ({_f(m['nearest_repeat_tiles'], '.2f')})"
                f"{_of(m['targets_with_repeats'], m['targets'])} | "
                f"{_f(m['detail_correlation_median'], '.3f')} | "
                f"{_pct(m.get('detail_retention'))} | "
                f"{_pct(m.get('discernible_area'))} / {_pct(m.get('discernible_area_level0'))}"
                f" / {_pct(m.get('discernible_tiles'))} |"
            )
    return lines


def _per_target(q: Mapping[str, Any]) -> list[str]:
    systems = [s for s in SYSTEMS if s != GRID_REF]
    lines = [
        "| target | preset | tiles | " + " | ".join(systems) + f" | {GRID_REF} |",
        "|---|---|---|" + "---|" * (len(systems) + 1),
    ]
    rows = q["rows"]
    for name in q["targets"]:
        ref = rows.get(f"{name}/{ANY_PRESET}/{GRID_REF}")
        for preset in q["presets"]:
            here = [rows.get(f"{name}/{preset}/{s}") for s in systems]
            if here[0] is None:
                continue
            cells = " | ".join(_f(r["psnr_y_2pct"]) if r else "-" for r in here)
            lines.append(
                f"| {name} | {preset} | {here[0]['tile_count']} | {cells} | "
                f"{_f(ref['psnr_y_2pct']) if ref else '-'} |"
            )
    return lines


def _of(part: int, whole: int) -> str:
    """``", 5 of 7 targets"`` when not all of them, else nothing."""
    return "" if part == whole else f", {part} of {whole} targets"


def _yes(ok: bool) -> str:
    return "**met**" if ok else "**not met**"


def aims(report: Mapping[str, Any]) -> list[str]:
    """Plain verdicts on the three aims of issue #8, per preset, from the means."""
    q = report["quality"]
    rows, presets = q["rows"], q["presets"]
    lines = ["## Aims", ""]
    ref = q["means"].get(ANY_PRESET, {}).get(GRID_REF)
    lines.append(
        f"1. *Beat {REFERENCE_PSNR} dB (Metapixel's 32 px grid) with a median tile >= "
        f"{AIM_CELLS:g}x a 32 px cell.*"
        + (
            f" Our own 32 px grid scores {ref['psnr_y_2pct']:.1f} dB (CIEDE2000 "
            f"{ref['ciede2000_2pct']:.1f}) on the same targets and library: matching the "
            "cells' mean colour is exactly what a blurred comparison rewards, so it is a "
            "far stronger baseline than Metapixel's figure."
            if ref
            else ""
        )
    )
    for preset in presets:
        m = q["means"].get(preset, {})
        if OURS not in m:
            continue
        ours_, raw = m[OURS], m[OURS_RAW]
        by_count, weighted = ours_["median_area_cells"], ours_["weighted_median_area_cells"]
        ok_raw = raw["psnr_y_2pct"] > REFERENCE_PSNR and by_count >= AIM_CELLS
        ok = ours_["psnr_y_2pct"] > REFERENCE_PSNR and by_count >= AIM_CELLS
        tile_note = (
            f" (the median tile is {AIM_CELLS / by_count:.0f}x too small by count"
            + ("" if weighted >= AIM_CELLS else ", and still too small area-weighted")
            + ")"
            if by_count < AIM_CELLS
            else ""
        )
        own = ""
        if ref:
            beats = [v > ref["psnr_y_2pct"] for v in (raw["psnr_y_2pct"], ours_["psnr_y_2pct"])]
            own = (
                f". Against our own 32 px grid ({ref['psnr_y_2pct']:.1f} dB) the PSNR alone: "
                f"uncorrected {'above' if beats[0] else 'below'}, corrected "
                f"{'above' if beats[1] else 'below'}"
            )
        lines.append(
            f"   - {preset}: PSNR-Y 2% {raw['psnr_y_2pct']:.1f} dB uncorrected, "
            f"{ours_['psnr_y_2pct']:.1f} dB corrected; median tile {by_count:.2f} cells by "
            f"count ({weighted:.1f} area-weighted). Uncorrected: {_yes(ok_raw)}; corrected: "
            f"{_yes(ok)}{tile_note}{own}."
        )
    lines.append(
        f"2. *Beat the grid at equal tile count by >= {AIM_GAIN_DB:g} dB* (PSNR-Y 2%, mean "
        "of the per-target differences; uncorrected against the plain grid, corrected "
        "against the grid with the 30% overlay, the baseline's own post-processing)."
    )
    for preset in presets:
        keys = sorted({k.split("/")[0] for k in rows if k.endswith(f"/{preset}/{OURS}")})
        if not keys:
            continue

        def gains(a: str, b: str, keys=keys, preset=preset) -> list[float]:
            return [
                rows[f"{n}/{preset}/{a}"]["psnr_y_2pct"] - rows[f"{n}/{preset}/{b}"]["psnr_y_2pct"]
                for n in keys
            ]

        raw_gain, gain = gains(OURS_RAW, GRID), gains(OURS, OVER)
        lines.append(
            f"   - {preset}: uncorrected - grid {statistics.fmean(raw_gain):+.1f} dB "
            f"(min {min(raw_gain):+.1f}, {sum(g >= AIM_GAIN_DB for g in raw_gain)}/"
            f"{len(keys)} targets >= {AIM_GAIN_DB:g}): "
            f"{_yes(statistics.fmean(raw_gain) >= AIM_GAIN_DB)}; corrected - grid+overlay "
            f"{statistics.fmean(gain):+.1f} dB (min {min(gain):+.1f}, "
            f"{sum(g >= AIM_GAIN_DB for g in gain)}/{len(keys)}): "
            f"{_yes(statistics.fmean(gain) >= AIM_GAIN_DB)}."
        )
    lines.append(
        f"3. *Detail correlation >= {AIM_DETAIL:g} after post-processing, where the overlay "
        "baseline smears it* (median over the tiles of one collage, then mean and min over "
        "the targets)."
    )
    for preset in presets:
        ours_rows = [r for k, r in rows.items() if k.endswith(f"/{preset}/{OURS}")]
        over_rows = [r for k, r in rows.items() if k.endswith(f"/{preset}/{OVER}")]
        over10_rows = [r for k, r in rows.items() if k.endswith(f"/{preset}/{OVER_10}")]
        if not ours_rows:
            continue

        def stat(rs: list[Mapping[str, Any]]) -> tuple[float, float]:
            values = [r["detail_correlation_median"] for r in rs]
            return statistics.fmean(values), min(values)

        (om, omin), (vm, vmin), (v10, _) = stat(ours_rows), stat(over_rows), stat(over10_rows)
        smear = "smears it" if vm < AIM_DETAIL else "does **not** fall below the aim"
        lines.append(
            f"   - {preset}: ours {om:.3f} (min {omin:.3f}): {_yes(omin >= AIM_DETAIL)}; the "
            f"30% overlay at the same count {vm:.3f} (min {vmin:.3f}), at 10x {v10:.3f}: the "
            f"overlay {smear} by this measure."
        )
    lines += [
        "",
        "The detail correlation of the overlay is about 0.7 s_m / sqrt(0.49 s_m^2 + 0.09 s_t^2) "
        "per tile (s_m, s_t: the photo's and the target's high-pass detail), high wherever "
        "the photo has more fine detail than the target: it measures how much of the photo's "
        "detail survives, not how much target detail is painted over it. Look at the sheet.",
    ]
    return lines


def render_markdown(report: dict[str, Any]) -> str:
    q = report["quality"]
    lines = [
        "# Quality against baselines",
        "",
        f"- Machine: {machine_line(report['machine'])}",
        f"- Code: {code_line(report['code_at_start'])}",
        *(
            ["- **The engine's sources changed during the run**: compare with a clean rerun."]
            if report.get("code_changed_during_run")
            else []
        ),
        f"- Command: `{report['command']}`" + (" (quick)" if report["quick"] else ""),
        f"- Library: `{q['library']['store']}` ({q['library']['photos']} photos); targets "
        f"({len(q['targets'])}): {', '.join(q['targets'])}; {q['size']} px, seed {q['seed']}, "
        f"{q['processes']} processes; elapsed {report['elapsed_s'] / 60:.1f} min",
        "- Grid: square cells (right and bottom cells cut by the border), each filled with the "
        "whole photo centre-cropped to a square whose mean CIELAB colour is the nearest to the "
        "cell's (cKDTree, repeats allowed); side chosen so the cell count is the closest to "
        "the collage's tile count (or 10x). Overlay: 0.7 x mosaic + 0.3 x target. For a "
        "grid the detail correlation is of the output against the plain mosaic (1 for the "
        "plain grid by construction).",
        "- Repeats: tiles whose photo is also placed in another tile. Nearest repeat: how "
        "close two tiles showing the same photo come, mean over the targets that have a "
        "repeat; ours: between the tiles' centroids, in px and in sides of the median tile "
        "(square root of its area); a grid: on its cell map, in cells (1 = side by side, "
        "1.41 = diagonal) and px (cells x cell side).",
        "- PSNR of luminance after a Gaussian blur of sigma = 1/2/4% of the diagonal; CIEDE2000 "
        "after the 2% blur; means over the targets.",
        "",
        *(
            [f"**Quick run at {q['size']} px**: the aims and Metapixel's figure are for "
             "1024 px, so the verdicts below are not comparable.", ""]
            if q["size"] != SIZE
            else []
        ),
        *aims(report),
        "",
        "## Means per system",
        "",
        *_table(q["means"]),
        "",
        "## PSNR-Y at 2% per target (dB)",
        "",
        *_per_target(q),
        "",
        *(
            ["Errors: " + "; ".join(f"{k}: {v}" for k, v in q["errors"].items()), ""]
            if q["errors"]
            else []
        ),
        "![quality vs tile size](quality_scatter.png)",
        "",
        "![contact sheet](quality_sheet.png)",
        "",
    ]
    return "\n".join(lines)


# --------------------------------------------------------------------------- main


def run(args: argparse.Namespace) -> dict[str, Any] | None:
    report: dict[str, Any] = report_header(quick=args.quick)
    _, targets = dev_inputs(args, "bench_quality")
    if not targets:
        return None
    names = sorted(targets)
    if args.quick:
        names = [SPEED_TARGET] if SPEED_TARGET in targets else names[:1]
    presets = ("balanced",) if args.quick else PRESETS
    size = QUICK_SIZE if args.quick else SIZE
    start = time.perf_counter()
    report["quality"] = bench(args.photos, targets, presets, names, size=size,
                              warmup=not args.quick)
    report["elapsed_s"] = time.perf_counter() - start
    report["code_at_end"] = end = code_version()
    report["code_changed_during_run"] = end != report["code_at_start"]
    return report


def main(argv: list[str] | None = None) -> int:
    quick = f"1 target, balanced only, {QUICK_SIZE} px, no warm-up"
    args = dev_parser(__doc__, quick).parse_args(argv)
    report = run(args)
    if report is None:
        return emit(None, "", as_json=args.json)
    sheet = report["quality"].pop("sheet")
    write_json(args.out / "quality.json", report)
    size = report["quality"]["size"]
    write_png(args.out / "quality_scatter.png", render_scatter(report["quality"]["means"], size))
    if sheet:
        write_png(args.out / "quality_sheet.png", render_sheet(sheet, size))
    markdown = render_markdown(report)
    (args.out / "quality.md").write_text(markdown)
    log(f"wrote {args.out / 'quality.md'} in {report['elapsed_s'] / 60:.1f} min")
    return emit(report, markdown, as_json=args.json)


if __name__ == "__main__":
    sys.exit(main())
