"""A zip of 2,000 photos in one upload: does it stream with bounded memory and index at
the engine's rate?

The scaled-out service on loopback (bench/load_harness.py). The zip holds the photos
cycled to ``--count`` files, copies with bytes appended after the image data (new
content hashes, same pixels; bench_index.replicate), stored uncompressed as cameras'
JPEGs are. It goes up in one POST /libraries/{id}/images; meanwhile the RSS of the API
process and of the worker processes is sampled every 50 ms from /proc, and their peak
(``VmHWM``, reset just before) read at the end. Indexing runs from the upload's answer
until no photo is pending; the engine's own rate on the same files (one process, as
the indexing task uses, in this process after the service is idle) is the reference.

    .venv/bin/python bench/load_upload.py [--count 2000] [--quick] [--json]
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
import zipfile
from pathlib import Path
from typing import Any

import httpx
from bench_index import index_once, replicate
from common import log, report_header
from load_harness import (
    account,
    add_service_arguments,
    finish_report,
    header_lines,
    peak_rss,
    photo_set,
    problems_lines,
    reset_peak,
    rss_bytes,
    running_service,
    unavailable,
)

MB = 2**20


def make_zip(photos: list[Path], count: int, work: Path) -> tuple[Path, dict[str, Path]]:
    files = replicate({p.name: p for p in photos}, count, work / "replicas")
    archive = work / f"photos-{count}.zip"
    with zipfile.ZipFile(archive, "w", zipfile.ZIP_STORED) as out:
        for name, path in sorted(files.items()):
            out.write(path, name)
    return archive, files


class MemorySampler:
    """VmRSS of the API and of each worker process every ``interval`` seconds, in a thread."""

    def __init__(self, service, interval: float = 0.05) -> None:
        self.service, self.interval = service, interval
        self.peaks: dict[str, int] = {"api": 0, "worker processes (sum)": 0,
                                      "worker process (largest)": 0}
        self.samples = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        while not self._stop.is_set():
            workers = [rss_bytes(p) for p in self.service.worker_pids()]
            for key, value in (("api", rss_bytes(self.service.api.pid)),
                               ("worker processes (sum)", sum(workers)),
                               ("worker process (largest)", max(workers, default=0))):
                self.peaks[key] = max(self.peaks[key], value)
            self.samples += 1
            self._stop.wait(self.interval)

    def __enter__(self) -> MemorySampler:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()


def upload_and_index(service, archive: Path, timeout: float) -> dict[str, Any]:
    headers = account(service.url, "upload@example.com")
    main, *pool = service.worker_pids()
    pids = {"api": service.api.pid, f"worker main (pid {main})": main,
            **{f"worker pool process (pid {p})": p for p in pool}}
    with httpx.Client(base_url=service.url, headers=headers, timeout=timeout) as client:
        library = client.post("/libraries", json={"name": "upload"}).json()["id"]
        before = {name: rss_bytes(pid) for name, pid in pids.items()}
        reset = all(reset_peak(pid) for pid in pids.values())
        timeline: list[tuple[float, int]] = []
        with MemorySampler(service) as sampler, archive.open("rb") as handle:
            started = time.perf_counter()
            answer = client.post(f"/libraries/{library}/images",
                                 files={"files": (archive.name, handle, "application/zip")})
            uploaded = time.perf_counter()
            log(f"upload answered {answer.status_code} after {uploaded - started:.1f} s")
            body = answer.json() if answer.status_code == 200 else {"error": answer.text}
            deadline = uploaded + timeout
            while time.perf_counter() < deadline:
                states = client.get(f"/libraries/{library}").json()["states"]
                timeline.append((time.perf_counter() - uploaded, states.get("indexed", 0)))
                if not states.get("pending"):
                    break
                time.sleep(0.25)
            indexed_at = time.perf_counter()
        peaks = {name: peak_rss(pid) for name, pid in pids.items()}
    results = body.get("files", [])
    return {"status": answer.status_code, "upload_s": uploaded - started,
            "index_s": indexed_at - uploaded, "states": states, "timeline": timeline,
            "accepted": body.get("accepted"), "duplicates": body.get("duplicates"),
            "rejected": [r for r in results if r["status"] == "rejected"][:20],
            "error": body.get("error"), "rss_before": before, "rss_peak": peaks,
            "peak_reset": reset, "sampled_peaks": sampler.peaks, "samples": sampler.samples}


def steady_rate(timeline: list[tuple[float, int]], total: int) -> float | None:
    """Photos/s between 10% and 90% indexed (leaves out start-up and the last batch)."""
    low = next((p for p in timeline if p[1] >= 0.1 * total), None)
    high = next((p for p in timeline if p[1] >= 0.9 * total), None)
    if low is None or high is None or high[0] <= low[0]:
        return None
    return (high[1] - low[1]) / (high[0] - low[0])


def markdown(report: dict[str, Any]) -> list[str]:
    run, setup = report["run"], report["setup"]
    api_growth = (run["rss_peak"]["api"] - run["rss_before"]["api"]) / MB
    workers = {k: v for k, v in run["rss_peak"].items() if k.startswith("worker")}
    all_in = (run["accepted"] == setup["count"] and run["states"].get("indexed") == setup["count"]
              and not run["states"].get("pending") and not run["states"].get("rejected"))
    steady = report["steady_photos_per_s"]
    lines = [
        "# Load: one upload of a large zip", "", *header_lines(report),
        "Service: `photocollage api` (uvicorn, 1 process) + `photocollage worker "
        "--concurrency 2`, Redis broker, PostgreSQL database, on loopback.", "",
        f"Zip: {setup['count']} photos from {setup['photos']}, cycled (copies with bytes "
        f"appended after the image data), stored uncompressed: {setup['zip_bytes'] / MB:.0f} MB.",
        "", "## Upload and indexing", "",
        f"- All {setup['count']} accepted and indexed: **{'yes' if all_in else 'no'}** "
        f"(answer {run['status']}: accepted {run['accepted']}, duplicates {run['duplicates']}, "
        f"rejected {len(run['rejected'])}; states after indexing {run['states']})",
        f"- Upload (one request, until the answer): **{run['upload_s']:.1f} s** "
        f"({setup['zip_bytes'] / MB / run['upload_s']:.0f} MB/s)",
        f"- Indexing (from the answer until none is pending): **{run['index_s']:.1f} s, "
        f"{report['photos_per_s']:.0f} photos/s**"
        + (f" ({steady:.0f} photos/s between 10% and 90%)" if steady else ""),
        f"- The engine on the same files, one process (`update_index(workers=1)`, as the "
        f"indexing task runs it): {report['engine_photos_per_s']:.0f} photos/s; the service "
        f"reaches **{100 * report['photos_per_s'] / report['engine_photos_per_s']:.0f}%** of it",
        "", "## Memory", "",
        "| process | RSS before | peak during upload + indexing |", "|---|---:|---:|",
        f"| API | {run['rss_before']['api'] / MB:.0f} MB | {run['rss_peak']['api'] / MB:.0f} MB |",
        *(f"| {name} | {run['rss_before'][name] / MB:.0f} MB | {peak / MB:.0f} MB |"
          for name, peak in workers.items()), "",
        f"The API grew by {api_growth:.0f} MB for a {setup['zip_bytes'] / MB:.0f} MB upload "
        f"({100 * api_growth * MB / setup['zip_bytes']:.0f}% of it; bounded: "
        f"**{'yes' if report['bounded'] else 'no'}**, the rule being growth < half the zip, "
        "as holding the zip in memory would add at least its size). Peaks are `VmHWM` after a reset"
        + ("" if run["peak_reset"] else " (the reset failed: lifetime peaks)")
        + f"; the sampled maximum ({run['samples']} samples every 50 ms): "
        + ", ".join(f"{k} {v / MB:.0f} MB" for k, v in run["sampled_peaks"].items()) + ".", ""]
    if run["rejected"]:
        lines += ["Rejected (first 20):", ""] + [f"- {r['name']}: {r['reason']}"
                                                 for r in run["rejected"]] + [""]
    return lines + problems_lines(report["problems"])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    add_service_arguments(parser)
    parser.add_argument("--count", type=int, default=2000, help="photos in the zip")
    parser.add_argument("--timeout", type=float, default=900.0)
    args = parser.parse_args(argv)
    if args.quick:
        args.count = 500
    if reason := unavailable(args):
        log(f"load_upload: skipped, {reason}")
        return 0
    report: dict[str, Any] = report_header(quick=args.quick)
    with running_service(args, workers=2) as service:
        photos, _, about = photo_set(args.photos, service.root)
        archive, files = make_zip(photos, args.count, service.root)
        zip_bytes = archive.stat().st_size
        log(f"{archive.name}: {zip_bytes / MB:.0f} MB")
        run = upload_and_index(service, archive, args.timeout)
        started = time.perf_counter()
        index_once(files, service.root / "reference-store", 1)
        engine_s = time.perf_counter() - started
    accepted = run["accepted"] or 0
    report |= {"setup": {"photos": about, "count": args.count, "zip_bytes": zip_bytes},
               "run": run, "problems": service.problems, "engine_index_s": engine_s,
               "engine_photos_per_s": len(files) / engine_s,
               "photos_per_s": accepted / run["index_s"] if run["index_s"] else 0.0,
               "steady_photos_per_s": steady_rate(run["timeline"], accepted)}
    report["bounded"] = run["rss_peak"]["api"] - run["rss_before"]["api"] < 0.5 * zip_bytes
    finish_report("load_upload", report, markdown(report), args)
    return 0 if run["accepted"] == args.count else 1


if __name__ == "__main__":
    sys.exit(main())
