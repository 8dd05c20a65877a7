"""Collage time and memory against output size (worker.engine.pipeline).

Run on demand, never by the tests::

    python bench/bench_size.py [--photos DIR] [--targets DIR] [--quick] [--json] [--out DIR]

``skimage__astronaut.png`` (else the first target), ``balanced`` preset, seed 0, the
1,000-photo augmented library of ``bench_collage.py`` (cached in ``bench/.cache/``), 2
processes (matching in a pool, as the service runs it), at 512, 1024, 2048 and 4096 px on
the long side: stage timings, total wall time and peak RSS of the main process and of the
pool workers; one warm-up per size, then 3 rounds that run every size in turn (median, min,
max), so that the ratios between sizes are measured under the same load.

Writes ``size.md``, ``size.json`` and ``size_chart.png`` to ``--out`` (default
``bench/report``); prints the markdown, or all numbers with ``--json`` (progress on stderr).
``--quick``: 100 photos, 256 and 512 px, no warm-up, 1 run.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from bench_collage import (
    SEED,
    SPEED_TARGET,
    STAGES,
    WORKERS,
    collage,
    digest,
    speed_library,
)
from charts import GREY, Series, log_panel, text
from common import (
    REPO,
    code_line,
    code_version,
    dev_inputs,
    dev_parser,
    emit,
    log,
    machine_line,
    pool_peak_rss,
    pool_reset_peak_rss,
    report_header,
    summary,
    write_json,
)

from worker.engine.io import read_image, write_png
from worker.engine.parallel import executor_runner, process_pool
from worker.engine.store import Library

SIZES = (512, 1024, 2048, 4096)
QUICK_SIZES = (256, 512)
PHOTOS = 1_000
QUICK_PHOTOS = 100
PRESET = "balanced"


# --------------------------------------------------------------------------- measuring


def one_run(target, library, runner, pool, size: int) -> dict[str, Any]:
    """One collage at ``size`` px with the pool workers' peak RSS reset before it."""
    pool_reset_peak_rss(pool, WORKERS)
    done, wall, peak, start_rss = collage(target, library, PRESET, runner, size=size)
    workers = pool_peak_rss(pool, WORKERS)
    return {
        "wall_s": wall,
        "timings": done.plan["timings"],
        "shape": list(done.labels.shape),
        "tiles": done.plan["metrics"]["tiles"]["tile_count"],
        "digest": digest(done),
        "main_peak_rss": peak,
        "main_start_rss": start_rss,
        "workers_peak_rss": sum(workers.values()),
    }


def summarise(rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Medians (min, max) over the runs of one size; peaks are the largest."""
    stages = {s: summary([r["timings"].get(s, 0.0) for r in rows]) for s in STAGES}
    main = max(r["main_peak_rss"] for r in rows)
    workers = max(r["workers_peak_rss"] for r in rows)
    height, width = rows[0]["shape"]
    return {
        "shape": rows[0]["shape"],
        "megapixels": height * width / 1e6,
        "tile_count": rows[0]["tiles"],
        "wall_s": summary([r["wall_s"] for r in rows]),
        "stages_s": stages,
        "stage_sum_s": sum(v["median"] for v in stages.values()),
        "peak_rss_main_bytes": main,
        "start_rss_main_bytes": min(r["main_start_rss"] for r in rows),
        "peak_rss_workers_bytes": workers,
        "peak_rss_total_bytes": main + workers,
        "identical_placements": len({r["digest"] for r in rows}) == 1,
    }


def bench(target: np.ndarray, store: Path, sizes: Sequence[int], runs: int,
          warmup: bool) -> dict[str, Any]:
    """Every size in ``sizes``: a warm-up each (if ``warmup``), then ``runs`` rounds."""
    library = Library.open(store)
    records: dict[int, list[dict[str, Any]]] = {size: [] for size in sizes}
    pool = process_pool(WORKERS, preload=["worker.engine.pipeline"])
    try:
        runner = executor_runner(pool, str(library.root))
        for rnd in range(0 if warmup else 1, runs + 1):  # 0: the warm-up
            for size in sizes:
                row = one_run(target, library, runner, pool, size)
                tag = f"run {rnd}/{runs}" if rnd else "warm-up"
                log(f"  {size:>5} px, {tag}: {row['wall_s']:.1f} s, {row['tiles']} tiles")
                if rnd:
                    records[size].append(row)
    finally:
        pool.shutdown()
    results = {size: summarise(rows) for size, rows in records.items()}
    first = results[sizes[0]]["wall_s"]["median"]
    for res in results.values():
        res["wall_vs_smallest"] = res["wall_s"]["median"] / first
        res["s_per_megapixel"] = res["wall_s"]["median"] / res["megapixels"]
    return {"photos": len(library), "results": results}


# --------------------------------------------------------------------------- report

#: RGB per stage (and the total), as in the usual ten-colour palette.
COLOURS = {
    "wall": (30, 30, 30),
    "features": (148, 103, 189),
    "tiling": (44, 160, 44),
    "matching": (31, 119, 180),
    "compositing": (214, 39, 40),
    "metrics": (255, 127, 14),
    "postprocess": (140, 86, 75),
}


def render_chart(report: Mapping[str, Any]) -> np.ndarray:
    """Left: wall time and stage medians against the long side (log-log) with a dashed
    line proportional to the pixel count; right: peak RSS (main, workers, total)."""
    results = report["sizes"]["results"]
    sizes = [int(s) for s in results]
    rows = [results[s] for s in results]
    canvas = np.full((460, 1100, 3), 255, np.uint8)
    walls = [r["wall_s"]["median"] for r in rows]
    pixels = [walls[0] * r["megapixels"] / rows[0]["megapixels"] for r in rows]
    timing = [Series("total wall time", COLOURS["wall"], walls, "square")]
    timing += [
        Series(s, COLOURS[s], [r["stages_s"][s]["median"] for r in rows]) for s in STAGES
    ]
    timing.append(Series("proportional to pixels", GREY, pixels, dashed=True))
    log_panel(canvas, (10, 30, 640, 460), sizes, timing, title="seconds (median)",
              x_label="long side (px)", y_label="seconds", legend_width=170)
    gb = 2.0**30
    memory = [
        Series("main + workers", COLOURS["wall"],
               [r["peak_rss_total_bytes"] / gb for r in rows], "square"),
        Series("main process", COLOURS["compositing"],
               [r["peak_rss_main_bytes"] / gb for r in rows]),
        Series(f"{WORKERS} pool workers", COLOURS["matching"],
               [r["peak_rss_workers_bytes"] / gb for r in rows]),
    ]
    log_panel(canvas, (650, 30, 1090, 460), sizes, memory, title="peak RSS (GiB)",
              x_label="long side (px)", y_label="GiB", legend_width=130)
    s = report["sizes"]
    text(canvas, f"Collage time and memory vs output size: {s['target']}, {s['preset']}, "
         f"{s['photos']:,} photos, {WORKERS} processes, seed {SEED}", (10, 22), 0.55)
    return canvas


def _s(stats: Mapping[str, float]) -> str:
    return f"{stats['median']:.2f} ({stats['min']:.2f}-{stats['max']:.2f})"


def _gb(value: float) -> str:
    return f"{value / 2**30:.2f}"


def _tables(s: Mapping[str, Any]) -> list[str]:
    lines = [
        "| long side | shape (H x W) | tiles | wall (s) | x smallest | s per MP | "
        "peak RSS (GiB): main + workers = total | main at start | same placements |",
        "|---" * 9 + "|",
    ]
    for size, r in s["results"].items():
        lines.append(
            f"| {size} | {r['shape'][0]} x {r['shape'][1]} | {r['tile_count']} | "
            f"{_s(r['wall_s'])} | {r['wall_vs_smallest']:.2f} | {r['s_per_megapixel']:.2f} | "
            f"{_gb(r['peak_rss_main_bytes'])} + {_gb(r['peak_rss_workers_bytes'])} = "
            f"{_gb(r['peak_rss_total_bytes'])} | {_gb(r['start_rss_main_bytes'])} | "
            f"{'yes' if r['identical_placements'] else 'NO'} |"
        )
    lines += [
        "",
        "Stages (s, median (min-max); `metrics` includes the per-pass accuracy):",
        "",
        "| long side | " + " | ".join(STAGES) + " | sum of medians |",
        "|---" * (len(STAGES) + 2) + "|",
    ]
    for size, r in s["results"].items():
        cells = " | ".join(_s(r["stages_s"][stage]) for stage in STAGES)
        lines.append(f"| {size} | {cells} | {r['stage_sum_s']:.2f} |")
    return lines


def render_markdown(report: Mapping[str, Any]) -> str:
    s = report["sizes"]
    warm = "one warm-up per size, then " if s["warmup"] else "no warm-up, "
    lines = [
        "# Collage time against output size",
        "",
        f"- Machine: {machine_line(report['machine'])}",
        f"- Code: {code_line(report['code_at_start'])}"
        + ("; **the engine's sources changed during the run**"
           if report["code_changed_during_run"] else ""),
        f"- Command: `{report['command']}`" + (" (quick)" if report["quick"] else ""),
        f"- Target `{s['target']}`, preset `{s['preset']}`, seed {SEED}, {s['photos']:,} "
        f"photos (`{Path(s['store']).relative_to(REPO)}`), {WORKERS} processes (matching in "
        f"the pool); {warm}{s['runs']} round(s) running every size in turn; elapsed "
        f"{report['elapsed_s'] / 60:.1f} min",
        "- Peak RSS: `VmHWM` of the main process and of each pool worker, reset before every "
        "collage, largest over the runs; RSS counts the store pages a run touched.",
        "- A shared machine: other work ran at the same time, so read the min-max spreads.",
        "",
        *_tables(s),
        "",
        "![time and memory vs output size](size_chart.png)",
        "",
    ]
    return "\n".join(lines)


# --------------------------------------------------------------------------- main


def run(args: argparse.Namespace) -> dict[str, Any] | None:
    report = report_header(quick=args.quick)
    sources, targets = dev_inputs(args, "bench_size")
    if not targets:
        return None
    name = SPEED_TARGET if SPEED_TARGET in targets else sorted(targets)[0]
    sizes, runs = (QUICK_SIZES, 1) if args.quick else (SIZES, 3)
    count = QUICK_PHOTOS if args.quick else PHOTOS
    start = time.perf_counter()
    log(f"[size] library of {count:,} photos")
    info = speed_library(sources, count)
    report["sizes"] = {"target": name, "preset": PRESET, "runs": runs, "warmup": not args.quick,
                       "store": info["store"], "library_how": info["how"]}
    report["sizes"] |= bench(read_image(targets[name]), info["store"], sizes, runs,
                             warmup=not args.quick)
    report["elapsed_s"] = time.perf_counter() - start
    report["code_changed_during_run"] = code_version() != report["code_at_start"]
    return report


def main(argv: list[str] | None = None) -> int:
    quick = f"{QUICK_PHOTOS} photos, {' and '.join(map(str, QUICK_SIZES))} px, no warm-up, 1 run"
    args = dev_parser(__doc__, quick).parse_args(argv)
    report = run(args)
    if report is None:
        return emit(None, "", as_json=args.json)
    write_json(args.out / "size.json", report)
    write_png(args.out / "size_chart.png", render_chart(report))
    markdown = render_markdown(report)
    (args.out / "size.md").write_text(markdown)
    log(f"wrote {args.out / 'size.md'}, size.json, size_chart.png in "
        f"{report['elapsed_s'] / 60:.1f} min")
    return emit(report, markdown, as_json=args.json)


if __name__ == "__main__":
    sys.exit(main())
