"""Is the API responsive under load? Status reads at a fixed rate with many SSE streams open.

The scaled-out service on loopback (bench/load_harness.py). One account, a library
and ``--jobs`` long collage jobs (1024 px, balanced, 3 levels), so both worker
processes are busy and every job has live events; ``--no-jobs`` starts no worker (the
jobs stay queued, the streams stay open and poll the database all the same).
``--streams`` clients hold GET /collages/{id}/events open (a stream whose job ends
moves to a job still running); meanwhile GET /collages/{id} goes out at ``--rate``
per second for ``--duration`` seconds after a warm-up, open loop: the i-th request is
due at i / rate whatever the answers and its latency counts from then (no coordinated
omission). The aim (issue 7): p99 < 200 ms at 200 requests/s with 100 open streams.

    .venv/bin/python bench/load_api.py [--streams 100] [--rate 200] [--duration 30]
                                       [--jobs 10] [--no-jobs] [--quick] [--json]
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import sys
from dataclasses import dataclass, field
from typing import Any

import httpx
from common import log, report_header, summary
from load_harness import (
    LATENCY_HEADER,
    CpuMeter,
    Reader,
    Service,
    account,
    add_service_arguments,
    cpu_line,
    finish_report,
    header_lines,
    latency_row,
    latency_summary,
    library_with_photos,
    open_loop,
    photo_set,
    problems_lines,
    running_service,
    unavailable,
    upload_target,
    wait_indexed,
)

AIM_P99_MS = 200.0
TERMINAL_EVENTS = ("event: done", "event: failed", "event: cancelled")


@dataclass
class Streams:
    """What the SSE clients saw."""

    open: int = 0
    opened: int = 0
    moved: int = 0
    events: int = 0
    open_ms: list[float] = field(default_factory=list)
    errors: dict[str, int] = field(default_factory=dict)
    finished: set[str] = field(default_factory=set)

    def error(self, kind: str) -> None:
        self.errors[kind] = self.errors.get(kind, 0) + 1


async def hold_stream(client: httpx.AsyncClient, jobs: list[str], first: int,
                      headers: dict[str, str], seen: Streams) -> None:
    """Keep one event stream open (until cancelled), on the next unfinished job when its
    job ends."""
    loop = asyncio.get_running_loop()
    i = first
    while True:
        job = jobs[i % len(jobs)]
        asked = loop.time()
        try:
            async with client.stream("GET", f"/collages/{job}/events", headers=headers) as r:
                if r.status_code != 200:
                    seen.error(f"HTTP {r.status_code}")
                    await asyncio.sleep(1.0)
                    continue
                seen.open += 1
                seen.opened += 1
                seen.open_ms.append((loop.time() - asked) * 1000)
                try:
                    async for line in r.aiter_lines():
                        if line.startswith("event: "):
                            seen.events += 1
                        if line in TERMINAL_EVENTS:
                            seen.finished.add(job)
                finally:
                    seen.open -= 1
        except httpx.HTTPError as exc:
            seen.error(type(exc).__name__)
            await asyncio.sleep(1.0)
            continue
        unfinished = [k for k in range(len(jobs)) if jobs[k] not in seen.finished]
        if not unfinished:
            return
        i = unfinished[i % len(unfinished)]
        seen.moved += 1


async def load(service: Service, headers: dict[str, str], jobs: list[str],
               args: argparse.Namespace) -> dict[str, Any]:
    url, seen = service.url, Streams()
    sse = httpx.AsyncClient(base_url=url, timeout=httpx.Timeout(10.0, read=None),
                            limits=httpx.Limits(max_connections=args.streams + 8))
    reads = Reader(url)
    holders = [asyncio.create_task(hold_stream(sse, jobs, i, headers, seen))
               for i in range(args.streams)]
    try:
        for _ in range(150):  # at most 15 s
            if seen.opened >= args.streams:
                break
            await asyncio.sleep(0.1)
        log(f"{seen.open} streams open")

        def request(i: int) -> tuple[str, dict[str, str]]:
            return f"/collages/{jobs[i % len(jobs)]}", headers

        warm = await open_loop(reads, request, args.rate, args.warmup)
        open_counts: list[int] = []

        async def count_open() -> None:
            while True:
                open_counts.append(seen.open)
                await asyncio.sleep(0.1)

        counter = asyncio.create_task(count_open())
        events_before, meter = seen.events, CpuMeter(service)
        samples = await open_loop(reads, request, args.rate, args.duration)
        cores = meter.cores()
        counter.cancel()
        events = seen.events - events_before
    finally:
        for task in holders:
            task.cancel()
        await asyncio.gather(*holders, return_exceptions=True)
        await sse.aclose()
        reads.close()
    return {"warmup": latency_summary(warm), "reads": latency_summary(samples),
            "cpu_cores": cores,
            "streams": {"wanted": args.streams, "opened": seen.opened, "moved": seen.moved,
                        "open_min": min(open_counts, default=0),
                        "open_max": max(open_counts, default=0),
                        "events_in_window": events, "errors": seen.errors,
                        "open_ms": summary(seen.open_ms) if seen.open_ms else None}}


def job_states(client: httpx.Client, jobs: list[str]) -> list[str]:
    """Each job's state; after the first that cannot be read (the API is stuck), no more."""
    states: list[str] = []
    for job in jobs:
        try:
            states.append(client.get(f"/collages/{job}", timeout=10).json()["state"])
        except (httpx.HTTPError, ValueError, KeyError) as exc:
            states += [f"unknown ({type(exc).__name__})"] * (len(jobs) - len(states))
            break
    return states


def markdown(report: dict[str, Any]) -> list[str]:
    reads, streams, setup = report["reads"], report["streams"], report["setup"]
    open_ms = streams["open_ms"] or {"median": 0.0, "max": 0.0}
    met = report["aim_met"]
    errors = ", ".join(f"{k}: {v}" for k, v in streams["errors"].items()) or "none"
    return [
        "# Load: API latency with open event streams", "", *header_lines(report),
        f"Service: `photocollage api` (uvicorn, {setup.get('api_workers', 1)} process(es)) + "
        + (f"`photocollage worker --concurrency 2` running {setup['jobs']} collage jobs "
           f"({setup['size']} px, balanced, 3 levels; {setup['running_at_end']} still running "
           "or queued at the end)" if setup["with_jobs"]
           else f"no worker ({setup['jobs']} jobs queued)")
        + f", Redis broker, PostgreSQL database, on loopback. Photos: {setup['photos']}, "
        f"{setup['library_photos']} in the library; target `{setup['target']}`.", "",
        f"Load: {streams['wanted']} SSE streams (GET /collages/{{id}}/events) held open, and "
        f"GET /collages/{{id}} at {report['rate']:.0f}/s for {report['duration']:.0f} s after "
        f"a {report['warmup_s']:.0f} s warm-up, open loop: latency from the scheduled send "
        "time, a request counts as an error if it is not 200 within 10 s.", "",
        "## Status reads", "", LATENCY_HEADER, latency_row(reads), "",
        f"Aim p99 < {AIM_P99_MS:.0f} ms with no errors: **{'met' if met else 'not met'}** "
        f"(p99 {reads.get('p99_ms', float('nan')):.1f} ms). The client's own lag "
        f"(p99 of how late it sent): {reads.get('client_late_p99_ms', 0):.1f} ms.", "",
        f"Warm-up (not counted): {latency_row(report['warmup'])}", "",
        "## Event streams", "",
        f"- open during the window: min {streams['open_min']}, max {streams['open_max']} "
        f"(of {streams['wanted']}); opened {streams['opened']} times, moved to another job "
        f"{streams['moved']} times",
        f"- time to open a stream: median {open_ms['median']:.1f} ms, max "
        f"{open_ms['max']:.1f} ms",
        f"- events received in the window: {streams['events_in_window']}; stream errors: "
        f"{errors}",
        f"- CPU cores used in the window: {cpu_line(report['cpu_cores'])}", "",
        *problems_lines(report["problems"])]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    add_service_arguments(parser)
    parser.add_argument("--streams", type=int, default=100)
    parser.add_argument("--rate", type=float, default=200.0, help="status reads per second")
    parser.add_argument("--duration", type=float, default=30.0, help="seconds measured")
    parser.add_argument("--warmup", type=float, default=3.0, help="seconds not measured")
    parser.add_argument("--jobs", type=int, default=10)
    parser.add_argument("--size", type=int, default=1024, help="of the jobs (px)")
    parser.add_argument("--library-photos", type=int, default=100)
    parser.add_argument("--no-jobs", action="store_true",
                        help="no worker: the jobs stay queued")
    parser.add_argument("--api-workers", type=int, default=1,
                        help="HTTP processes of `photocollage api` (PHOTOCOLLAGE_API_WORKERS)")
    args = parser.parse_args(argv)
    if args.quick:
        args.duration, args.warmup = 10.0, 1.0
    if reason := unavailable(args):
        log(f"load_api: skipped, {reason}")
        return 0
    report: dict[str, Any] = report_header(quick=args.quick)
    workers = 0 if args.no_jobs else 2
    with running_service(args, workers=workers, quota_jobs=str(args.jobs),
                         max_concurrent_jobs=str(args.jobs),
                         api_workers=str(args.api_workers)) as service:
        photos, target, about = photo_set(args.photos, service.root)
        photos = photos[:args.library_photos]
        headers = account(service.url, "load@example.com")
        library = library_with_photos(service.url, headers, "load", photos)
        with httpx.Client(base_url=service.url, headers=headers, timeout=30) as client:
            if workers:
                wait_indexed(client, library)
            target_id = upload_target(service.url, headers, target)
            jobs = []
            for k in range(args.jobs):
                answer = client.post("/collages", json={
                    "library_id": library, "target_id": target_id, "seed": k,
                    "params": {"size": args.size}})
                answer.raise_for_status()
                jobs.append(answer.json()["id"])
            run = asyncio.run(load(service, headers, jobs, args))
            states = job_states(client, jobs)
            for job, state in zip(jobs, states, strict=True):
                if state in ("queued", "running"):
                    with contextlib.suppress(httpx.HTTPError):  # so the worker stops soon
                        client.post(f"/collages/{job}/cancel", timeout=10)
    report |= run | {"rate": args.rate, "duration": args.duration, "warmup_s": args.warmup,
                     "problems": service.problems,
                     "setup": {"photos": about, "target": target.name,
                               "library_photos": len(photos),
                               "jobs": args.jobs, "size": args.size,
                               "api_workers": args.api_workers,
                               "with_jobs": bool(workers), "job_states_at_end": states,
                               "running_at_end": sum(s in ("queued", "running")
                                                     for s in states)}}
    reads = report["reads"]
    report["aim_met"] = bool(reads.get("requests")) and not reads["errors"] and (
        reads["p99_ms"] < AIM_P99_MS)
    finish_report("load_api", report, markdown(report), args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
