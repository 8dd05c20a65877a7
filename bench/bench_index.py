"""Benchmark of library indexing (worker.engine.index) and store loading (worker.engine.store).

Run on demand, never by the tests::

    python bench/bench_index.py [--photos DIR] [--count N] [--repeat R] [--json]

Measures, each after a warm-up, as the median (and min/max) of ``--repeat`` runs:

- indexing throughput (photos/s) into a fresh store with 2 worker processes and
  with 1 (in-process), on the photo folder and on its >= 1 MP subset;
- re-indexing an unchanged library of 1,000 files;
- store bytes per photo (segments, JPEGs, manifest);
- ``Library.open`` of a 10,000-photo store.

Targets: >= 120 photos/s over 2 cores; re-index of 1,000 unchanged photos < 1 s;
load of a 10,000-photo store < 0.5 s.

Default photos: ``../shared/data/dev/library`` next to the repository when present,
else synthetic JPEGs. Larger counts than the folder holds are made by appending
bytes after the JPEG end marker (new content hashes, same pixels).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from common import machine, timed, write_json
from PIL import Image

from worker.engine.index import IndexFinished, IndexSummary, find_images, update_index
from worker.engine.store import Library

REPO = Path(__file__).resolve().parent.parent
DEFAULT_PHOTOS = REPO.parent / "shared" / "data" / "dev" / "library"
TARGETS = {"photos_per_s_2_workers": 120.0, "reindex_1000_s": 1.0, "open_10000_s": 0.5}


def synthetic_photos(folder: Path, count: int, seed: int = 0) -> dict[str, Path]:
    """``count`` photo-like 1600x1200 JPEGs (~1.9 MP)."""
    rng = np.random.default_rng(seed)
    folder.mkdir(parents=True, exist_ok=True)
    sources = {}
    for i in range(count):
        small = (rng.random((12, 16, 3)) * 255).astype(np.uint8)
        image = cv2.resize(small, (1600, 1200), interpolation=cv2.INTER_CUBIC)
        noise = rng.normal(0, 6, image.shape)
        image = np.clip(image + noise, 0, 255).astype(np.uint8)
        path = folder / f"synthetic-{i:04d}.jpg"
        Image.fromarray(image).save(path, quality=88)
        sources[path.name] = path
    return sources


def replicate(sources: dict[str, Path], count: int, folder: Path) -> dict[str, Path]:
    """``count`` files with distinct content from ``sources``, cycling through them.

    Copies beyond the originals get ``n`` extra bytes after the image data, so
    they hash differently but decode to the same pixels.
    """
    folder.mkdir(parents=True, exist_ok=True)
    names = sorted(sources)
    out = {}
    for i in range(count):
        name = names[i % len(names)]
        data = sources[name].read_bytes()
        if i >= len(names):
            data += b"\0" * (i // len(names))
        target = folder / f"{i:05d}-{Path(name).name}"
        target.write_bytes(data)
        out[target.name] = target
    return out


def megapixels(path: Path) -> float:
    with Image.open(path) as image:
        return image.size[0] * image.size[1] / 1e6


def index_once(sources: dict[str, Path], store: Path, workers: int) -> IndexSummary:
    shutil.rmtree(store, ignore_errors=True)
    summary = None
    for event in update_index(sources, store, workers=workers):
        if isinstance(event, IndexFinished):
            summary = event.summary
    assert summary is not None
    return summary


def bench_throughput(sources: dict[str, Path], work: Path, repeat: int,
                     warmup: int = 1) -> dict[str, Any]:
    mp = [megapixels(p) for p in sources.values()]
    result: dict[str, Any] = {
        "photos": len(sources),
        "megapixels_mean": round(float(np.mean(mp)), 3),
        "megapixels_median": round(float(np.median(mp)), 3),
        "bytes_mean": int(np.mean([p.stat().st_size for p in sources.values()])),
    }
    for workers in (2, 1):
        store = work / f"store-w{workers}"
        timing = timed(lambda w=workers, s=store: index_once(sources, s, w), repeat,
                       warmup=warmup)
        timing["photos_per_s"] = len(sources) / timing["median"]
        result[f"workers_{workers}"] = timing
    result["speed_up_2_vs_1"] = (result["workers_2"]["photos_per_s"]
                                 / result["workers_1"]["photos_per_s"])
    return result


def store_bytes(store: Path, photos: int) -> dict[str, float]:
    parts = {"segments": 0, "thumbnails": 0, "previews": 0, "manifest": 0}
    for path in store.rglob("*"):
        if not path.is_file():
            continue
        size = path.stat().st_size
        if path.parent.name == "segments":
            parts["segments"] += size
        elif path.name.endswith(".thumb.jpg"):
            parts["thumbnails"] += size
        elif path.name.endswith(".preview.jpg"):
            parts["previews"] += size
        elif path.name == "manifest.json":
            parts["manifest"] += size
    total = sum(parts.values())
    return {"total_per_photo": total / photos,
            **{f"{k}_per_photo": v / photos for k, v in parts.items()}}


def bench_reindex(sources: dict[str, Path], work: Path, repeat: int) -> dict[str, Any]:
    """1,000 unchanged files (hard links to the photos: duplicates, so described once)."""
    folder = work / "reindex-1000"
    folder.mkdir()
    names = sorted(sources)
    for i in range(1000):
        source = sources[names[i % len(names)]]
        target = folder / f"{i:04d}-{source.name}"
        try:
            os.link(source, target)
        except OSError:
            shutil.copy2(source, target)
    store = work / "reindex-store"
    files = find_images(folder)
    index_once(files, store, workers=2)

    def reindex() -> None:
        summary = None
        for event in update_index(find_images(folder), store, workers=2):
            if isinstance(event, IndexFinished):
                summary = event.summary
        assert summary is not None and summary.unchanged == 1000, summary

    timing = timed(reindex, repeat * 2)
    timing["files"] = 1000
    timing["includes"] = "folder walk + stat of 1,000 files + manifest load"
    return timing


def synthetic_store(store: Path, target: Path, photos: int) -> None:
    """A store of ``photos`` entries made from a real one: its segments (hard-linked) and
    manifest photo entries replicated under fake sha256 values pointing at the same rows."""
    target.mkdir(parents=True)
    shutil.copytree(store / "segments", target / "segments", copy_function=os.link)
    shutil.copytree(store / "photos", target / "photos", copy_function=os.link)
    manifest = json.loads((store / "manifest.json").read_text())
    real = list(manifest["photos"].items())
    files_by_sha = {entry["sha256"]: entry for entry in manifest["files"].values()}
    photos_out, files_out = {}, {}
    for i in range(photos):
        sha, entry = real[i % len(real)]
        fake = sha if i < len(real) else f"{i:08x}{sha[8:]}"
        name = f"copy-{i:05d}/{entry['names'][0]}"
        photos_out[fake] = {**entry, "names": [name]}
        files_out[name] = {**files_by_sha[sha], "sha256": fake}
    manifest["photos"] = photos_out
    manifest["files"] = files_out
    (target / "manifest.json").write_text(json.dumps(manifest, separators=(",", ":")))


def bench_open(store: Path, work: Path, repeat: int) -> dict[str, Any]:
    big = work / "store-10000"
    synthetic_store(store, big, 10_000)
    library = Library.open(big)
    assert len(library) == 10_000
    timing = timed(lambda: Library.open(big), repeat * 2)
    rng = np.random.default_rng(0)
    picks = rng.integers(0, len(library), 1000)
    start = time.perf_counter()
    for i in picks:
        library.features(int(i), 1)
    timing["features_level1_ms"] = (time.perf_counter() - start) / len(picks) * 1e3
    timing["photos"] = len(library)
    timing["manifest_bytes"] = (big / "manifest.json").stat().st_size
    timing["how"] = ("manifest photo entries of the indexed folder replicated under fake "
                     "sha256 values pointing at the same segment rows (segments hard-linked)")
    return timing


def run(photos: Path | None, count: int | None, repeat: int, *, large_count: int = 100,
        warmup: int = 1) -> dict[str, Any]:
    """Every measurement; ``large_count``: the 1-2.5 MP photos are replicated to that many;
    ``warmup``: untimed runs before each indexing measurement."""
    report: dict[str, Any] = {"machine": machine(), "targets": TARGETS, "warmup": warmup}
    with tempfile.TemporaryDirectory(prefix="bench-index-") as tmp:
        work = Path(tmp)
        if photos is not None and photos.is_dir():
            sources = find_images(photos)
            report["photos_source"] = str(photos)
        else:
            sources = synthetic_photos(work / "synthetic", count or 200)
            report["photos_source"] = "synthetic 1600x1200 JPEGs"
        if count is not None and count != len(sources):
            sources = replicate(sources, count, work / "replicated")
            report["photos_source"] += f" (replicated to {count})"
        report["throughput_all"] = bench_throughput(sources, work / "all", repeat, warmup)
        large = {n: p for n, p in sources.items() if 1.0 <= megapixels(p) <= 2.5}
        if large and len(large) < len(sources):
            large = replicate(large, max(large_count, len(large)), work / "large-photos")
            report["throughput_1_to_2.5_mp"] = bench_throughput(large, work / "large", repeat,
                                                                warmup)
        store = work / "all" / "store-w2"
        report["store_bytes"] = store_bytes(store, len(Library.open(store)))
        report["reindex_1000_unchanged"] = bench_reindex(sources, work, repeat)
        report["open_10000"] = bench_open(store, work, repeat)
    return report


def report_text(report: dict[str, Any]) -> str:
    """The report as plain text lines (what the script prints)."""
    lines: list[str] = []
    add = lines.append
    m = report["machine"]
    add(f"machine: {m['cpu_count']} CPUs, {m['platform']}, Python {m['python']}, "
        f"numpy {m['numpy']}, OpenCV {m['opencv']}, Pillow {m['pillow']}, "
        f"load average at start {m['load_average']}")
    add(f"photos: {report['photos_source']}")
    for key in ("throughput_all", "throughput_1_to_2.5_mp"):
        if key not in report:
            continue
        t = report[key]
        add(f"\nindexing {key.removeprefix('throughput_')}: {t['photos']} photos, "
            f"{t['megapixels_mean']:.2f} MP mean ({t['megapixels_median']:.2f} median), "
            f"{t['bytes_mean'] / 1e3:.0f} kB mean")
        for workers in (2, 1):
            w = t[f"workers_{workers}"]
            add(f"  workers={workers}: {w['photos_per_s']:6.1f} photos/s  (median "
                f"{w['median']:.2f} s, min {w['min']:.2f}, max {w['max']:.2f}, "
                f"{w['runs']} runs)")
        add(f"  speed-up 2 vs 1 workers: {t['speed_up_2_vs_1']:.2f}x   "
            f"(target >= {TARGETS['photos_per_s_2_workers']:.0f} photos/s with 2)")
    b = report["store_bytes"]
    add(f"\nstore bytes per photo: {b['total_per_photo'] / 1e3:.0f} kB "
        f"(segments {b['segments_per_photo'] / 1e3:.0f} kB, previews "
        f"{b['previews_per_photo'] / 1e3:.0f} kB, thumbnails "
        f"{b['thumbnails_per_photo'] / 1e3:.0f} kB, manifest {b['manifest_per_photo']:.0f} B)")
    r = report["reindex_1000_unchanged"]
    add(f"re-index of 1,000 unchanged files: {r['median'] * 1e3:.1f} ms median "
        f"(min {r['min'] * 1e3:.1f}, max {r['max'] * 1e3:.1f}; "
        f"target < {TARGETS['reindex_1000_s'] * 1e3:.0f} ms)")
    o = report["open_10000"]
    add(f"Library.open of {o['photos']:,} photos: {o['median'] * 1e3:.1f} ms median "
        f"(min {o['min'] * 1e3:.1f}, max {o['max'] * 1e3:.1f}; target < "
        f"{TARGETS['open_10000_s'] * 1e3:.0f} ms); manifest {o['manifest_bytes'] / 1e6:.1f} MB;"
        f" features(i, 1) {o['features_level1_ms']:.3f} ms")
    add(f"  ({o['how']})")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--photos", type=Path,
                        default=DEFAULT_PHOTOS if DEFAULT_PHOTOS.is_dir() else None,
                        help=f"folder of photos (default {DEFAULT_PHOTOS} when present, "
                             "else synthetic)")
    parser.add_argument("--count", type=int, default=None,
                        help="number of photos (subset or replicated)")
    parser.add_argument("--repeat", type=int, default=3, help="timed runs per measurement")
    parser.add_argument("--quick", action="store_true",
                        help="50 photos (and 50 of 1-2.5 MP), no warm-up, 1 timed run")
    parser.add_argument("--json", action="store_true", help="print the report as JSON")
    parser.add_argument("--out", type=Path, default=REPO / "bench" / "report",
                        help="report folder (index.json, index.md)")
    args = parser.parse_args(argv)
    large_count, warmup = 100, 1
    if args.quick:
        args.count, args.repeat, large_count, warmup = args.count or 50, 1, 50, 0
    report = run(args.photos, args.count, args.repeat, large_count=large_count, warmup=warmup)
    report["command"] = " ".join(["python", *sys.argv])
    text = report_text(report)
    write_json(args.out / "index.json", report)
    (args.out / "index.md").write_text(
        f"# Indexing benchmark\n\nCommand: `{report['command']}`\n\n```\n{text}\n```\n")
    if args.json:
        json.dump(report, sys.stdout, indent=2)
        print()
    else:
        print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
