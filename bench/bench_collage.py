"""End-to-end benchmark of the collage pipeline (worker.engine.pipeline): speed, scale, quality.

Run on demand, never by the tests::

    python bench/bench_collage.py [--photos DIR] [--targets DIR] [--quick] [--json] [--out DIR]

1. Speed and scale: a 1024 px, 3-level ``balanced`` collage of ``skimage__astronaut.png``
   (else the first target) with libraries of 100, 1,000 and 10,000 photos: stage timings and
   total wall time with 1 process and with 2 (interleaved in the same run), the median, min
   and max of 3 runs after a warm-up of each; peak memory; ``Library.open`` time. The larger
   libraries are the dev photos augmented (crops, flips, colour and brightness shifts), cached
   in ``bench/.cache/augmented-N/`` and indexed once into ``bench/.cache/store-N/``.
2. Quality: every target x preset (discernible, balanced, accurate) at 1024 px with the whole
   dev library (``bench/.cache/store-dev/``): accuracy at viewing distance of the uncorrected
   and the corrected collage, tile sizes, photo use, detail kept, wall time; means per preset
   beside the reference figures of ``../shared/data/dev/README.md``.
3. ``--out`` (default ``bench/report``): ``collage.md``, ``collage.json`` and
   ``collage_sheet.png`` (per target: target | uncorrected | corrected, balanced preset).

``--quick``: libraries of 100 and 300 only, 512 px, no warm-up, 1 timed run, 1 target,
balanced only. Seeds are pinned: a run reproduces the same collages. Progress goes to
stderr; stdout gets the markdown report, or with ``--json`` all numbers as JSON.
"""

from __future__ import annotations

import argparse
import gc
import hashlib
import json
import statistics
import sys
import time
import traceback
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from common import (
    REPO,
    code_line,
    code_version,
    contact_sheet,
    dev_inputs,
    dev_parser,
    emit,
    log,
    machine_line,
    peak_rss_bytes,
    pool_peak_rss,
    release_memory,
    report_header,
    reset_peak_rss,
    summary,
    timed,
    write_json,
)

from worker.engine import pipeline
from worker.engine.index import IndexFinished, find_images, update_index
from worker.engine.io import encode_jpeg, read_image, write_png
from worker.engine.parallel import executor_runner, process_pool
from worker.engine.params import make_params
from worker.engine.store import Library

CACHE = REPO / "bench" / ".cache"

SPEED_TARGET = "skimage__astronaut.png"
SPEED_LIBRARIES = (100, 1_000, 10_000)
QUICK_LIBRARIES = (100, 300)
PRESETS = ("discernible", "balanced", "accurate")
SIZE = 1024
QUICK_SIZE = 512  # --quick: collages at 512 px, a quarter of the pixels
SEED = 0  # the collages' rng
WORKERS = 2
STAGES = ("features", "tiling", "matching", "compositing", "metrics", "postprocess")

#: ../shared/data/dev/README.md, 1024 px, mean of the 7 targets (Metapixel 1.0.2).
REFERENCE = {
    "grid, 32 px cells": {"psnr_y_2pct": 22.1, "ciede2000_2pct": 13.1},
    "grid, 64 px cells": {"psnr_y_2pct": 22.0, "ciede2000_2pct": 13.7},
    "grid, 64 px, each photo once": {"psnr_y_2pct": 18.5, "ciede2000_2pct": 18.4},
    "flat image of the mean colour": {"psnr_y_2pct": 16.3, "ciede2000_2pct": 15.9},
    "hybrid: blurred target + one photo's detail": {"psnr_y_2pct": 29.0, "ciede2000_2pct": None},
}

# --------------------------------------------------------------------------- augmented libraries

AUGMENT_RECIPE = 1  # bump when the recipe below changes: cached folders are then rebuilt
AUGMENT_SEED = 20_240
AUGMENT_LONG_SIDE = 640
AUGMENT_QUALITY = 90
CROP_SCALES = (0.85, 0.7, 0.55)
CROP_ANCHORS = ((0.5, 0.5), (0.0, 0.0), (0.0, 1.0), (1.0, 0.0), (1.0, 1.0))  # (row, col)
#: identity, mirrored whole frame, then every crop plain and mirrored
VARIANTS = 2 + 2 * len(CROP_SCALES) * len(CROP_ANCHORS)
AUGMENT_HOW = (
    "Made from the dev photos in a seeded order (seed {seed}); photo i is source i mod {n} "
    "as variant i div {n}: variant 0 the photo itself, 1 its mirror image, 2-31 crops of "
    "{scales} of each side at the centre and the 4 corners, plain and mirrored; every variant "
    "but 0 also gets a brightness gain in [0.85, 1.15] and per-channel gains in [0.93, 1.07]; "
    "all written as JPEG q{quality}, at most {side} px on the long side. Augmented copies are "
    "distinct photos to the engine (near-duplicates to a viewer)."
)


def photo_order(sources: Mapping[str, Path]) -> list[str]:
    """The source names in the pinned shuffled order every augmented library starts with."""
    names = sorted(sources)
    order = np.random.default_rng(AUGMENT_SEED).permutation(len(names))
    return [names[i] for i in order]


def variant(rgb: np.ndarray, v: int, rng: np.random.Generator) -> np.ndarray:
    """Variant ``v`` (0 <= v < VARIANTS) of an (M, N, 3) float image (see AUGMENT_HOW)."""
    scale, anchor, mirror = 1.0, (0.5, 0.5), v == 1
    if v >= 2:
        crop, mirror = divmod(v - 2, 2)
        scale = CROP_SCALES[crop // len(CROP_ANCHORS)]
        anchor = CROP_ANCHORS[crop % len(CROP_ANCHORS)]
    h, w = rgb.shape[:2]
    ch, cw = max(1, round(h * scale)), max(1, round(w * scale))
    r0, c0 = round(anchor[0] * (h - ch)), round(anchor[1] * (w - cw))
    out = rgb[r0 : r0 + ch, c0 : c0 + cw]
    if mirror:
        out = out[:, ::-1]
    factor = AUGMENT_LONG_SIDE / max(ch, cw)
    if factor < 1:
        size = (max(1, round(cw * factor)), max(1, round(ch * factor)))
        out = cv2.resize(np.ascontiguousarray(out), size, interpolation=cv2.INTER_AREA)
    if v >= 1:
        gains = rng.uniform(0.85, 1.15) * rng.uniform(0.93, 1.07, 3)
        out = np.clip(out * gains.astype(np.float32), 0.0, 1.0)
    return np.ascontiguousarray(out, dtype=np.float32)


def augmented_folder(sources: Mapping[str, Path], count: int) -> tuple[Path, bool]:
    """``bench/.cache/augmented-<count>/`` with ``count`` photos; returns (folder, reused)."""
    folder = CACHE / f"augmented-{count}"
    names = photo_order(sources)
    most = VARIANTS * len(names)
    if count > most:
        msg = f"{len(names)} source photos make at most {most} augmented photos, not {count}"
        raise ValueError(msg)
    recipe = {"recipe": AUGMENT_RECIPE, "count": count, "sources": names}
    marker = folder / "recipe.json"
    if marker.is_file() and json.loads(marker.read_text()) == recipe:
        return folder, True
    if folder.exists():
        for old in folder.iterdir():
            old.unlink()
    folder.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    n = len(names)
    for p, name in enumerate(names):
        wanted = [v for v in range(VARIANTS) if v * n + p < count]
        if not wanted:
            continue
        min_side = round(AUGMENT_LONG_SIDE / min(CROP_SCALES))
        rgb = read_image(sources[name], min_long_side=min_side)
        stem = Path(name).with_suffix("").as_posix().replace("/", "__")
        for v in wanted:
            rng = np.random.default_rng((AUGMENT_SEED, p, v))
            data = encode_jpeg(variant(rgb, v, rng), AUGMENT_QUALITY)
            (folder / f"{v * n + p:05d}-v{v:02d}-{stem}.jpg").write_bytes(data)
        if (p + 1) % 50 == 0:
            log(
                f"  augmented-{count}: {p + 1}/{n} source photos, "
                f"{time.perf_counter() - start:.0f} s"
            )
    marker.write_text(json.dumps(recipe))
    log(f"  augmented-{count}: {count} photos written in {time.perf_counter() - start:.0f} s")
    return folder, False


def ensure_store(sources: Mapping[str, Path], store: Path) -> dict[str, Any]:
    """Bring ``store`` in step with ``sources`` (a no-op re-index when cached)."""
    summary_ = None
    for event in update_index(sources, store, workers=WORKERS):
        if isinstance(event, IndexFinished):
            summary_ = event.summary
    assert summary_ is not None
    return {
        "store": store,
        "photos": summary_.photos,
        "added": summary_.added,
        "unchanged": summary_.unchanged,
        "duplicates": summary_.duplicates,
        "rejected": len(summary_.rejected),
        "index_s": summary_.elapsed,
    }


def speed_library(sources: Mapping[str, Path], count: int) -> dict[str, Any]:
    folder, reused = augmented_folder(sources, count)
    log(f"  indexing {folder.name} into store-{count} ...")
    files = find_images(folder)
    info = ensure_store(files, CACHE / f"store-{count}")
    info["files"] = len(files)
    info["folder"] = folder
    info["folder_reused"] = reused
    info["how"] = (
        AUGMENT_HOW.format(
            seed=AUGMENT_SEED,
            n=len(sources),
            quality=AUGMENT_QUALITY,
            side=AUGMENT_LONG_SIDE,
            scales=", ".join(f"{s:g}" for s in CROP_SCALES),
        )
        if count > len(sources)
        else (
            f"{count} of the dev photos (seeded sample, seed {AUGMENT_SEED}), unaugmented, "
            f"re-encoded as JPEG q{AUGMENT_QUALITY} at most {AUGMENT_LONG_SIDE} px."
        )
    )
    return info


# --------------------------------------------------------------------------- one collage


def collage(target: np.ndarray, library: Library, preset: str, runner: Any = None, *,
            size: int = SIZE):
    """One collage at ``size`` px; returns (done event, wall seconds, peak RSS of this
    process during the run, RSS at its start)."""
    params = make_params({"size": size}, preset=preset)
    release_memory()
    reset_peak_rss()
    baseline = peak_rss_bytes()
    start = time.perf_counter()
    done = pipeline.run(target, library, params, rng=SEED, runner=runner)
    wall = time.perf_counter() - start
    return done, wall, peak_rss_bytes(), baseline


def digest(done: pipeline.Finished) -> str:
    """Hash of what the seed must reproduce: the label map and every tile's photo,
    size and translation (the pixels may differ in the last float bit, see
    :func:`bench_library`)."""
    placements = [(t["photo"]["sha256"], t["size"], t["translation"]) for t in done.plan["tiles"]]
    hasher = hashlib.sha1(np.ascontiguousarray(done.labels).tobytes())
    hasher.update(json.dumps(placements).encode())
    return hasher.hexdigest()[:12]


# --------------------------------------------------------------------------- speed and scale


def bench_library(target: np.ndarray, store: Path, runs: int, *, size: int = SIZE,
                  warmup: bool = True) -> dict[str, Any]:
    """1 process and 2 processes at ``size`` px, a warm-up of each (if ``warmup``), then
    ``runs`` rounds interleaving them.

    Every run has the same seed: the placements must be identical (``identical_placements``);
    ``result_max_abs_diff`` is the largest pixel difference from the first timed run.
    """
    library = Library.open(store)
    opening = timed(lambda: Library.open(store), 5)
    pool = process_pool(WORKERS, preload=["worker.engine.pipeline"])
    try:
        runners = {1: None, WORKERS: executor_runner(pool, str(library.root))}
        records: dict[int, list[dict[str, Any]]] = {k: [] for k in runners}
        first: np.ndarray | None = None
        pixel_diff = 0.0
        for rnd in range(-1 if warmup else 0, runs):  # -1: the warm-up
            for processes, runner in runners.items():
                done, wall, peak, baseline = collage(target, library, "balanced", runner,
                                                     size=size)
                tag = "warm-up" if rnd < 0 else f"run {rnd + 1}/{runs}"
                log(f"  {len(library):>6} photos, {processes} process(es), {tag}: {wall:.1f} s")
                if rnd >= 0:
                    if first is None:
                        first = done.result
                    pixel_diff = max(pixel_diff, float(np.abs(done.result - first).max()))
                    records[processes].append(
                        {
                            "wall_s": wall,
                            "main_peak_rss": peak,
                            "main_start_rss": baseline,
                            "digest": digest(done),
                            "timings": done.plan["timings"],
                            "tiles": done.plan["metrics"]["tiles"]["tile_count"],
                        }
                    )
                del done
        workers_peak = pool_peak_rss(pool, WORKERS)
    finally:
        pool.shutdown()
    modes = {}
    for processes, rows in records.items():
        stages = {s: summary([r["timings"].get(s, 0.0) for r in rows]) for s in STAGES}
        main_peak = max(r["main_peak_rss"] for r in rows)
        workers = sum(workers_peak.values()) if processes > 1 else 0
        modes[processes] = {
            "wall_s": summary([r["wall_s"] for r in rows]),
            "stages_s": stages,
            "stage_sum_s": sum(v["median"] for v in stages.values()),
            "peak_rss_main_bytes": main_peak,
            "start_rss_main_bytes": min(r["main_start_rss"] for r in rows),
            "peak_rss_workers_bytes": workers,
            "peak_rss_total_bytes": main_peak + workers,
            "tile_count": rows[0]["tiles"],
        }
    digests = {r["digest"] for rows in records.values() for r in rows}
    one, two = modes[1]["wall_s"]["median"], modes[WORKERS]["wall_s"]["median"]
    return {
        "photos": len(library),
        "open_s": opening,
        "processes": modes,
        "speed_up_2_vs_1": one / two,
        "identical_placements": len(digests) == 1,
        "result_max_abs_diff": pixel_diff,
        "workers_peak_rss_bytes": workers_peak,
    }


def bench_speed(sources, targets, counts, runs, *, size: int = SIZE,
                warmup: bool = True) -> dict[str, Any]:
    name = SPEED_TARGET if SPEED_TARGET in targets else sorted(targets)[0]
    target = read_image(targets[name])
    out: dict[str, Any] = {
        "target": name,
        "size": size,
        "preset": "balanced",
        "seed": SEED,
        "runs": runs,
        "warmup": int(warmup),
        "libraries": {},
        "results": {},
        "errors": {},
    }
    for count in counts:
        log(f"[speed] library of {count:,} photos")
        try:
            out["libraries"][count] = info = speed_library(sources, count)
            log(
                f"  store-{count}: {info['photos']} photos ({info['added']} added, "
                f"{info['unchanged']} unchanged, {info['index_s']:.1f} s)"
            )
            out["results"][count] = bench_library(target, info["store"], runs, size=size,
                                                  warmup=warmup)
        except Exception as exc:  # keep the other sizes: a benchmark reports, it does not stop
            log(traceback.format_exc())
            out["errors"][count] = f"{type(exc).__name__}: {exc}"
        gc.collect()
    results = out["results"]
    growth = {}
    measured = sorted(results)
    for small, big in zip(measured, measured[1:], strict=False):  # consecutive library sizes
        more, fewer = results[big]["processes"], results[small]["processes"]
        growth[f"{big}/{small}"] = {
            f"{p}_process": more[p]["wall_s"]["median"] / fewer[p]["wall_s"]["median"]
            for p in (1, WORKERS)
        } | {
            "matching_1_process": more[1]["stages_s"]["matching"]["median"]
            / fewer[1]["stages_s"]["matching"]["median"]
        }
    out["growth"] = growth
    return out


# --------------------------------------------------------------------------- quality


def area_weighted_median(labels: np.ndarray) -> int:
    """Area of the tile holding the median pixel, pixels ordered by their tile's area."""
    areas = np.sort(np.bincount(labels.ravel()))
    areas = areas[areas > 0]
    cumulative = np.cumsum(areas)
    return int(areas[np.searchsorted(cumulative, cumulative[-1] / 2)])


def quality_row(done: pipeline.Finished, wall: float) -> dict[str, Any]:
    m = done.plan["metrics"]
    uncorrected = m.get("uncorrected") or m["accuracy_uncorrected"]
    tiles = m["tiles"]
    weighted = area_weighted_median(done.labels)

    def scores(acc: Mapping[str, Any]) -> dict[str, float]:
        return {
            "psnr_y_1pct": acc["psnr_y"]["0.01"],
            "psnr_y_2pct": acc["psnr_y"]["0.02"],
            "psnr_y_4pct": acc["psnr_y"]["0.04"],
            "ciede2000_2pct": acc["ciede2000_2pct"],
        }

    return {
        "uncorrected": scores(uncorrected),
        "corrected": scores(m["accuracy"]),
        "tile_count": tiles["tile_count"],
        "median_area_px": tiles["area_px"]["median"],
        "median_area_cells": tiles["median_area_cells"],
        "weighted_median_area_px": weighted,
        "weighted_median_area_cells": weighted / (32 * 32),
        "distinct_photos": tiles["distinct_photos"],
        "repeats": tiles["repeats"],
        "detail_correlation_median": m.get("detail_correlation", {}).get("median"),
        "wall_s": wall,
        "timings": done.plan["timings"],
        "digest": digest(done),
    }


def _mean_rows(rows: list[dict[str, Any]]) -> dict[str, Any]:
    def mean(values: list[float | None]) -> float | None:
        values = [v for v in values if v is not None]
        return statistics.fmean(values) if values else None

    out: dict[str, Any] = {"targets": len(rows)}
    for key, value in rows[0].items():
        if isinstance(value, dict) and key != "timings":
            out[key] = {k: mean([r[key][k] for r in rows]) for k in value}
        elif isinstance(value, int | float):
            out[key] = mean([r[key] for r in rows])
    return out


def thumb(image: np.ndarray, box: tuple[int, int]) -> np.ndarray:
    """``image`` shrunk to fit a ``(height, width)`` box, aspect ratio kept."""
    h, w = image.shape[:2]
    scale = min(box[0] / h, box[1] / w)
    size = (max(1, round(w * scale)), max(1, round(h * scale)))
    return cv2.resize(np.asarray(image, np.float32), size, interpolation=cv2.INTER_AREA)


def bench_quality(
    photos: Path, targets: Mapping[str, Path], presets, names, sheet_box: tuple[int, int], *,
    size: int = SIZE, warmup: bool = True
) -> dict[str, Any]:
    log(f"[quality] indexing the dev library into {CACHE / 'store-dev'} ...")
    info = ensure_store(find_images(photos), CACHE / "store-dev")
    library = Library.open(info["store"])
    out: dict[str, Any] = {
        "library": info,
        "size": size,
        "warmup": warmup,
        "seed": SEED,
        "processes": WORKERS,
        "presets": list(presets),
        "targets": list(names),
        "rows": {},
        "means": {},
        "errors": {},
        "reference": REFERENCE,
    }
    sheet: list[tuple[str, list[np.ndarray]]] = []
    pool = process_pool(WORKERS, preload=["worker.engine.pipeline"])
    try:
        runner = executor_runner(pool, str(library.root))
        if warmup:  # worker start, library open
            collage(read_image(targets[names[0]]), library, "discernible", runner, size=size)
        for name in names:
            target = read_image(targets[name])
            for preset in presets:
                key = f"{name}/{preset}"
                try:
                    done, wall, _, _ = collage(target, library, preset, runner, size=size)
                except Exception as exc:
                    log(traceback.format_exc())
                    out["errors"][key] = f"{type(exc).__name__}: {exc}"
                    continue
                row = out["rows"][key] = quality_row(done, wall)
                log(
                    f"  {key}: {wall:.1f} s, PSNR-Y 2% {row['uncorrected']['psnr_y_2pct']:.1f}"
                    f" -> {row['corrected']['psnr_y_2pct']:.1f} dB, {row['tile_count']} tiles"
                )
                if preset == "balanced":
                    sheet.append(
                        (
                            name,
                            [
                                thumb(target, sheet_box),
                                thumb(done.uncorrected, sheet_box),
                                thumb(done.result, sheet_box),
                            ],
                        )
                    )
                del done
    finally:
        pool.shutdown()
    for preset in presets:
        rows = [r for k, r in out["rows"].items() if k.endswith(f"/{preset}")]
        if rows:
            out["means"][preset] = _mean_rows(rows)
    out["sheet"] = sheet
    return out


# --------------------------------------------------------------------------- report


def render_sheet(rows: list[tuple[str, list[np.ndarray]]], size: int = SIZE) -> np.ndarray:
    """Rows of (name, [target, uncorrected, corrected]) images (see ``contact_sheet``)."""
    return contact_sheet(rows, ("target", "uncorrected (strength 0)", "corrected"),
                         f"balanced, {size} px, seed {SEED}")


def _mb(value: float) -> str:
    return f"{value / 2**20:,.0f} MB"


def _s(stats: Mapping[str, float]) -> str:
    return f"{stats['median']:.2f} ({stats['min']:.2f}-{stats['max']:.2f})"


def _f(value: float | None, spec: str = ".1f") -> str:
    return "-" if value is None else format(value, spec)


def _speed_markdown(speed: dict[str, Any]) -> list[str]:
    runs = speed["runs"]
    lines = [
        "## 1. Speed and scale",
        "",
        f"Target `{speed['target']}`, {speed['size']} px, preset `{speed['preset']}` (3 levels), "
        f"seed {speed['seed']}. Seconds: median (min-max) of {runs} run(s) "
        + ("after one warm-up of each mode" if speed["warmup"] else "**without a warm-up** "
           "(the first collages include the pool's start and a cold page cache)")
        + f"; the 1- and {WORKERS}-process runs alternate, so the ratio is measured "
        "under the same load. With 2 processes only the matching runs in the pool (one "
        "chunked job list per pass); features, tiling, compositing and metrics stay in the "
        "main process.",
        "",
    ]
    for count, info in speed["libraries"].items():
        lines.append(
            f"- {count:,} photos: `{info['folder'].relative_to(REPO)}` -> "
            f"`{info['store'].relative_to(REPO)}` ({info['files']:,} files, "
            f"{info['photos']:,} distinct photos indexed; "
            f"{'cache reused' if info['folder_reused'] else 'built now'}). "
            f"{info['how']}"
        )
    lines += [
        "",
        f"| photos | Library.open (ms) | wall, 1 process (s) | wall, {WORKERS} processes "
        f"(s) | speed-up | peak RSS 1 process (at start) | peak RSS {WORKERS} processes: "
        "main + workers | tiles | same placements (max pixel diff) |",
        "|---" * 9 + "|",
    ]
    for count, res in speed["results"].items():
        one, two = res["processes"][1], res["processes"][WORKERS]
        lines.append(
            f"| {count:,} | {res['open_s']['median'] * 1e3:.1f} | {_s(one['wall_s'])} | "
            f"{_s(two['wall_s'])} | {res['speed_up_2_vs_1']:.2f}x | "
            f"{_mb(one['peak_rss_main_bytes'])} ({_mb(one['start_rss_main_bytes'])}) | "
            f"{_mb(two['peak_rss_total_bytes'])} = {_mb(two['peak_rss_main_bytes'])} + "
            f"{_mb(two['peak_rss_workers_bytes'])} | {one['tile_count']} | "
            f"{'yes' if res['identical_placements'] else 'NO'} "
            f"({res['result_max_abs_diff']:.1e}) |"
        )
    lines += [
        "",
        "Stages (s, median (min-max); `metrics` includes the per-pass accuracy):",
        "",
        "| photos | processes | " + " | ".join(STAGES) + " | sum of medians |",
        "|---" * (len(STAGES) + 3) + "|",
    ]
    for count, res in speed["results"].items():
        for processes, mode in res["processes"].items():
            cells = " | ".join(_s(mode["stages_s"][s]) for s in STAGES)
            lines.append(f"| {count:,} | {processes} | {cells} | {mode['stage_sum_s']:.2f} |")
    if speed["growth"]:
        lines.append("")
        for key, growth in speed["growth"].items():
            lines.append(
                f"- Time growth {key} photos: {growth['1_process']:.2f}x with 1 "
                f"process, {growth[f'{WORKERS}_process']:.2f}x with {WORKERS}; "
                f"matching stage {growth['matching_1_process']:.2f}x."
            )
    lines += [
        "",
        "Peak memory: peak RSS (`VmHWM` of `/proc/self/status`, reset before every "
        "collage through `/proc/self/clear_refs`) of the main process, the largest over "
        "the timed runs; pool workers report their own lifetime peak (`VmHWM`, warm-up "
        "included), summed. RSS counts the memory-mapped store pages the run touched; "
        "'at start' is the main process's RSS when the collage began, after `gc.collect()` "
        "and glibc `malloc_trim(0)` (without them glibc keeps ~0.4 GB of freed heap between "
        "collages; RSS stayed flat over 4 repeated collages: retention, not a leak). "
        "Same placements: label map and every tile's photo, "
        "size and translation identical over all timed runs of both modes (same seed); "
        "max pixel diff: largest difference of the corrected collage from the first run.",
    ]
    for count, error in speed["errors"].items():
        lines.append(f"- **error** with {count:,} photos: `{error}`")
    return lines


_ROW_HEAD = (
    "| PSNR-Y 1% / 2% / 4%, uncorrected (dB) | corrected (dB) | CIEDE2000 2%, uncorr. | "
    "corr. | tiles | median tile (px, cells) | area-weighted median tile (px, cells) | "
    "distinct photos | repeats | detail corr. | wall (s) |"
)


def _row_cells(row: Mapping[str, Any]) -> str:
    u, c = row["uncorrected"], row["corrected"]
    return (
        f"{u['psnr_y_1pct']:.1f} / {u['psnr_y_2pct']:.1f} / {u['psnr_y_4pct']:.1f} | "
        f"{c['psnr_y_1pct']:.1f} / {c['psnr_y_2pct']:.1f} / {c['psnr_y_4pct']:.1f} | "
        f"{u['ciede2000_2pct']:.1f} | {c['ciede2000_2pct']:.1f} | {row['tile_count']:.0f} | "
        f"{row['median_area_px']:,.0f} ({row['median_area_cells']:.2f}) | "
        f"{row['weighted_median_area_px']:,.0f} ({row['weighted_median_area_cells']:.1f}) | "
        f"{row['distinct_photos']:.0f} | {row['repeats']:.0f} | "
        f"{_f(row['detail_correlation_median'], '.3f')} | {row['wall_s']:.1f} |"
    )


def _quality_markdown(quality: dict[str, Any]) -> list[str]:
    info = quality["library"]
    lines = [
        "## 2. Quality",
        "",
        f"Every target x preset at {quality['size']} px with the whole dev library "
        f"({info['photos']} photos, `{info['store'].relative_to(REPO)}`), seed {quality['seed']}, "
        f"{quality['processes']} processes, one run each"
        f"{' after a warm-up' if quality.get('warmup', True) else ' (no warm-up)'}. "
        "Accuracy at viewing "
        "distance: luminance PSNR after a Gaussian blur of sigma = 1% / 2% / 4% of the "
        "diagonal, CIEDE2000 at 2%. Tile areas relative to a 32x32 px cell (the reference "
        "grid's); the area-weighted median is the area of the tile holding the median pixel. "
        "Detail corr.: median per-tile correlation of the corrected collage's high-pass "
        "detail with the uncorrected one (how much of each photo survives the correction).",
        "",
        "Means over targets per preset, beside the reference figures of "
        "`../shared/data/dev/README.md` (mean of 7 targets at 1024 px"
        + (f"; **not comparable** with this {quality['size']} px run" if quality["size"] != 1024
           else "")
        + "):",
        "",
        "| preset " + _ROW_HEAD,
        "|---" * 12 + "|",
    ]
    for preset, mean in quality["means"].items():
        lines.append(f"| **{preset}** ({mean['targets']} targets) | " + _row_cells(mean))
    for what, ref in REFERENCE.items():
        lines.append(
            f"| *reference: {what}* | - / {ref['psnr_y_2pct']:.1f} / - | | "
            f"{_f(ref['ciede2000_2pct'])} | | | "
            + (
                "1,024 (1.00) | 1,024 (1.0) |"
                if "32 px" in what
                else "4,096 (4.00) | 4,096 (4.0) |"
                if "64 px" in what
                else " | |"
            )
            + " | | | |"
        )
    lines += [
        "",
        "Compare the uncorrected collage with the grids (the matching alone) and the "
        "corrected one with the hybrid image (target base plus photo detail) together "
        "with the detail correlation.",
        "",
        "Per target:",
        "",
        "| target / preset " + _ROW_HEAD,
        "|---" * 12 + "|",
    ]
    for key, row in quality["rows"].items():
        lines.append(f"| {key} | " + _row_cells(row))
    for key, error in quality["errors"].items():
        lines.append(f"- **error** `{key}`: `{error}`")
    if quality.get("sheet_png"):
        lines += [
            "",
            f"Contact sheet: `{Path(quality['sheet_png']).name}` (per target: target | "
            "uncorrected | corrected, balanced preset).",
        ]
    return lines


def render_markdown(report: dict[str, Any]) -> str:
    m = report["machine"]
    lines = [
        "# Collage benchmark",
        "",
        f"- Machine: {machine_line(m)}",
        f"- Code: {code_line(report['code_at_start'])}",
        *(
            [
                "- **The engine's sources changed during the run** (now "
                f"{code_line(report['code_at_end'])}): modules already imported kept the old "
                "code; compare with a clean rerun."
            ]
            if report.get("code_changed_during_run")
            else []
        ),
        f"- Command: `{report['command']}`" + (" (quick)" if report["quick"] else ""),
        f"- Photos: `{report['photos']['folder']}` ({report['photos']['count']}); targets: "
        f"`{report['targets_folder']}`; elapsed {report['elapsed_s'] / 60:.1f} min",
        "- A shared machine: other work ran at the same time, so read the min-max spreads.",
        "",
        *_speed_markdown(report["speed"]),
        "",
        *_quality_markdown(report["quality"]),
        "",
    ]
    return "\n".join(lines)


# --------------------------------------------------------------------------- main


def run(args: argparse.Namespace) -> dict[str, Any] | None:
    report: dict[str, Any] = report_header(quick=args.quick)
    sources, targets = dev_inputs(args, "bench_collage")
    if not targets:
        return None
    report["photos"] = {"folder": args.photos, "count": len(sources)}
    report["targets_folder"] = args.targets
    start = time.perf_counter()
    quick = args.quick
    size, warmup = (QUICK_SIZE, False) if quick else (SIZE, True)
    counts = QUICK_LIBRARIES if quick else SPEED_LIBRARIES
    report["speed"] = bench_speed(sources, targets, counts, 1 if quick else 3, size=size,
                                  warmup=warmup)
    write_json(args.out / "collage.json", report)  # a checkpoint: the quality part is long
    names = sorted(targets)
    if quick:
        names = [SPEED_TARGET] if SPEED_TARGET in targets else names[:1]
    presets = ("balanced",) if quick else PRESETS
    report["quality"] = bench_quality(args.photos, targets, presets, names, (320, 420),
                                      size=size, warmup=warmup)
    report["elapsed_s"] = time.perf_counter() - start
    report["code_at_end"] = end = code_version()
    report["code_changed_during_run"] = end != report["code_at_start"]
    return report


def main(argv: list[str] | None = None) -> int:
    quick = f"100 and 300 photos, {QUICK_SIZE} px, no warm-up, 1 run, 1 target, balanced only"
    args = dev_parser(__doc__, quick).parse_args(argv)
    report = run(args)
    if report is None:
        return emit(None, "", as_json=args.json)
    sheet = report["quality"].pop("sheet")
    if sheet:
        report["quality"]["sheet_png"] = args.out / "collage_sheet.png"
    write_json(args.out / "collage.json", report)
    if sheet:
        write_png(args.out / "collage_sheet.png", render_sheet(sheet, report["quality"]["size"]))
    markdown = render_markdown(report)
    (args.out / "collage.md").write_text(markdown)
    log(
        f"wrote {args.out / 'collage.md'}, collage.json, collage_sheet.png "
        f"in {report['elapsed_s'] / 60:.1f} min"
    )
    return emit(report, markdown, as_json=args.json)


if __name__ == "__main__":
    sys.exit(main())
