"""Helpers shared by the benchmark scripts: machine metadata, timing statistics,
peak memory, JSON output. Public engine API only; nothing here is imported by the tests.
"""

from __future__ import annotations

import argparse
import contextlib
import ctypes
import gc
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import PIL

REPO = Path(__file__).resolve().parent.parent
SHARED = REPO.parent / "shared"
DEFAULT_PHOTOS = SHARED / "data" / "dev" / "library"
DEFAULT_TARGETS = SHARED / "data" / "dev" / "targets"
DEFAULT_OUT = REPO / "bench" / "report"


def cpu_model() -> str:
    """The CPU model name from ``/proc/cpuinfo`` (``platform.processor()`` elsewhere)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def memory_total_bytes() -> int | None:
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal:"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def machine() -> dict[str, Any]:
    """What the figures were measured on (call it at the start: the load average)."""
    return {
        "cpu_count": os.cpu_count(),
        "cpu_model": cpu_model(),
        "memory_total_bytes": memory_total_bytes(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "opencv": cv2.__version__,
        "pillow": PIL.__version__,
        "load_average": [round(x, 2) for x in os.getloadavg()],
    }


def code_version(paths: Sequence[str] = ("worker", "backend")) -> dict[str, Any]:
    """The commit measured, the uncommitted changes under ``paths`` and the newest
    modification time of their Python files (compare at start and end: others may be
    editing the engine while a benchmark runs)."""

    def git(*args: str) -> str | None:
        try:
            done = subprocess.run(
                ["git", "-C", str(REPO), *args],
                capture_output=True,
                text=True,
                timeout=10,
                check=True,
            )
        except (OSError, subprocess.SubprocessError):
            return None
        return done.stdout.strip()

    dirty = git("status", "--porcelain", "--", *paths)
    newest = max((f.stat().st_mtime for p in paths for f in (REPO / p).rglob("*.py")), default=0.0)
    return {
        "commit": git("rev-parse", "--short", "HEAD"),
        "subject": git("log", "-1", "--format=%s"),
        "uncommitted": dirty.splitlines() if dirty else [],
        "newest_source_mtime": newest,
    }


def code_line(code: Mapping[str, Any]) -> str:
    """The code version of a report (``code_version()``) as one markdown line."""
    dirty = code["uncommitted"]
    return f"commit `{code['commit']}` ({code['subject']})" + (
        f", uncommitted: {', '.join(f'`{d}`' for d in dirty)}" if dirty else ", clean"
    )


def machine_line(m: dict[str, Any]) -> str:
    memory = m.get("memory_total_bytes")
    memory_text = f", {memory / 2**30:.0f} GiB RAM" if memory else ""
    return (
        f"{m['cpu_count']} CPUs ({m['cpu_model']}){memory_text}, {m['platform']}, "
        f"Python {m['python']}, numpy {m['numpy']}, OpenCV {m['opencv']}, "
        f"Pillow {m['pillow']}; load average at start {m['load_average']}"
    )


def summary(values: Sequence[float]) -> dict[str, Any]:
    """Median, min, max and spread (max - min, and relative to the median) of ``values``."""
    if not values:
        msg = "summary of no values"
        raise ValueError(msg)
    median = statistics.median(values)
    spread = max(values) - min(values)
    return {
        "median": median,
        "min": min(values),
        "max": max(values),
        "spread": spread,
        "spread_pct": 100.0 * spread / median if median else 0.0,
        "runs": len(values),
    }


def timed(function: Callable[[], Any], repeat: int, *, warmup: int = 1) -> dict[str, Any]:
    """Wall time of ``function`` (seconds) summarised over ``repeat`` runs after ``warmup``."""
    for _ in range(warmup):
        function()
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return summary(times)


# --------------------------------------------------------------------------- memory

_STATUS = Path("/proc/self/status")
_CLEAR_REFS = Path("/proc/self/clear_refs")


def release_memory() -> None:
    """Collect garbage and hand freed heap back to the system (glibc ``malloc_trim``), so
    that a measurement starts from what is really held, not from the allocator's cache."""
    gc.collect()
    with contextlib.suppress(OSError, AttributeError):  # AttributeError: not glibc
        ctypes.CDLL(None).malloc_trim(0)


def reset_peak_rss() -> bool:
    """Reset this process's peak RSS (Linux ``VmHWM``) to its current RSS.

    Writes ``5`` to ``/proc/self/clear_refs`` (Linux >= 4.0); returns False where
    that is not possible, and :func:`peak_rss_bytes` then reports the lifetime peak.
    """
    try:
        _CLEAR_REFS.write_text("5")
    except OSError:
        return False
    return True


def peak_rss_bytes() -> int:
    """Peak resident set size of this process since start or the last :func:`reset_peak_rss`:
    ``VmHWM`` from ``/proc/self/status``, else ``getrusage(RUSAGE_SELF).ru_maxrss``."""
    try:
        for line in _STATUS.read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return _maxrss_bytes(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)


def _maxrss_bytes(value: int) -> int:
    return value if sys.platform == "darwin" else value * 1024  # kB on Linux


def worker_peak_rss(pause_s: float = 0.3) -> tuple[int, int]:
    """``(pid, peak RSS in bytes)`` of the calling process (:func:`peak_rss_bytes`: since
    it started or since :func:`worker_reset_peak_rss`); meant to be submitted to a process
    pool (a few times over, so every worker answers: each call pauses)."""
    time.sleep(pause_s)
    return os.getpid(), peak_rss_bytes()


def worker_reset_peak_rss(pause_s: float = 0.3) -> int:
    """:func:`reset_peak_rss` in the calling process (a pool worker); returns its pid."""
    time.sleep(pause_s)
    reset_peak_rss()
    return os.getpid()


def pool_peak_rss(pool: Any, workers: int) -> dict[int, int]:
    """Peak RSS of each process of ``pool`` (an executor) by pid: :func:`worker_peak_rss`
    submitted ``3 * workers`` times; a worker that never answers is missing."""
    futures = [pool.submit(worker_peak_rss) for _ in range(3 * workers)]
    peaks: dict[int, int] = {}
    for future in futures:
        pid, peak = future.result()
        peaks[pid] = max(peak, peaks.get(pid, 0))
    return peaks


def pool_reset_peak_rss(pool: Any, workers: int) -> set[int]:
    """Reset the peak RSS of the processes of ``pool`` (as :func:`pool_peak_rss` reaches
    them); returns the pids reset."""
    futures = [pool.submit(worker_reset_peak_rss) for _ in range(3 * workers)]
    return {future.result() for future in futures}


# --------------------------------------------------------------------------- output


def log(*parts: Any) -> None:
    """Progress for the person waiting: always on stderr, so ``--json`` stdout stays clean."""
    print(*parts, file=sys.stderr, flush=True)


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, float) and not np.isfinite(value):
        return None
    return value


def dump_json(report: dict[str, Any], stream: Any = None) -> None:
    """``report`` as indented JSON (numpy scalars, paths and NaN made plain)."""
    json.dump(_jsonable(report), stream or sys.stdout, indent=2)
    print(file=stream or sys.stdout)


def write_json(path: Path, report: dict[str, Any]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w") as handle:
        dump_json(report, handle)


def contact_sheet(rows: list[tuple[str, list[np.ndarray]]], titles: Sequence[str], note: str,
                  gap: int = 8) -> np.ndarray:
    """Rows of (name, images) under column ``titles``, each row captioned
    "name (note)", each image centred in its column (as wide as the widest image)."""
    from worker.engine.io import to_uint8

    font, caption = cv2.FONT_HERSHEY_SIMPLEX, 24
    cell_w = max(im.shape[1] for _, images in rows for im in images)
    columns = max(len(titles), max(len(images) for _, images in rows))
    heights = [max(im.shape[0] for im in images) for _, images in rows]
    shape = (caption + sum(caption + h + gap for h in heights), gap + columns * (cell_w + gap), 3)
    sheet = np.full(shape, 255, np.uint8)
    for col, title in enumerate(titles):
        x = gap + col * (cell_w + gap)
        cv2.putText(sheet, title, (x, 18), font, 0.55, (25, 25, 25), 1, cv2.LINE_AA)
    y = caption
    for (name, images), height in zip(rows, heights, strict=True):
        cv2.putText(sheet, f"{name} ({note})", (gap, y + 17), font, 0.5, (75, 75, 75), 1,
                    cv2.LINE_AA)
        for col, image in enumerate(images):
            h, w = image.shape[:2]
            left = gap + col * (cell_w + gap) + (cell_w - w) // 2
            sheet[y + caption : y + caption + h, left : left + w] = to_uint8(image)
        y += caption + height + gap
    return sheet


def report_header(*, quick: bool) -> dict[str, Any]:
    """What every report starts with: machine, code version, mode and the command line."""
    python = Path(sys.executable)
    if python.is_relative_to(REPO):
        python = python.relative_to(REPO)
    return {"machine": machine(), "code_at_start": code_version(), "quick": quick,
            "command": " ".join([str(python), *sys.argv])}


# --------------------------------------------------------------------------- command line


def dev_parser(doc: str, quick_help: str) -> argparse.ArgumentParser:
    """The options of the scripts that run on the dev photo set: ``--photos``,
    ``--targets``, ``--quick``, ``--json`` and ``--out``."""
    parser = argparse.ArgumentParser(description=doc.split("\n\n")[0])
    parser.add_argument("--photos", type=Path, default=DEFAULT_PHOTOS,
                        help=f"library photos (default {DEFAULT_PHOTOS})")
    parser.add_argument("--targets", type=Path, default=DEFAULT_TARGETS,
                        help=f"target images (default {DEFAULT_TARGETS})")
    parser.add_argument("--quick", action="store_true", help=quick_help)
    parser.add_argument("--json", action="store_true", help="print all numbers as JSON")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT,
                        help=f"report folder (default {DEFAULT_OUT})")
    return parser


def image_files(folder: Path) -> dict[str, Path]:
    """The images of ``folder`` by file name, sorted."""
    from worker.engine.index import find_images

    return {Path(name).name: path for name, path in sorted(find_images(folder).items())}


def dev_inputs(args: argparse.Namespace, script: str) -> tuple[dict[str, Path], dict[str, Path]]:
    """(library photos by relative name, targets by file name) from ``args.photos`` and
    ``args.targets``; both empty, with a line on stderr, when they are missing or too few
    (the benchmark is then skipped, not failed)."""
    from worker.engine.index import find_images
    from worker.engine.params import MIN_LIBRARY_PHOTOS

    missing = [str(p) for p in (args.photos, args.targets) if not p.is_dir()]
    if missing:
        log(f"{script}: skipped, no folder {', '.join(missing)} (the dev photo set lives in "
            "../shared/data/dev next to the repository)")
        return {}, {}
    photos, targets = find_images(args.photos), image_files(args.targets)
    if len(photos) < MIN_LIBRARY_PHOTOS or not targets:
        log(f"{script}: skipped, {len(photos)} photos in {args.photos} and {len(targets)} "
            f"targets in {args.targets}")
        return {}, {}
    return photos, targets


def emit(report: dict[str, Any] | None, markdown: str, *, as_json: bool) -> int:
    """Print the report (JSON with ``as_json``, else ``markdown``; ``{"skipped": true}``
    for None); returns the exit status."""
    if report is None:
        if as_json:
            dump_json({"skipped": True})
        return 0
    if as_json:
        dump_json(report)
    else:
        print(markdown)
    return 0
