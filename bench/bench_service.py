"""One collage job through the service on 1 worker process vs 2 worker processes.

Real components: the API in-process (httpx), Redis as the broker, SQLite as the
database, ``photocollage worker`` subprocesses. A pass's matching fans out as
``match_chunk`` tasks (worker/fanout.py), so a second worker should shorten a
job. Two workers index the library and then run the 2-worker jobs; a fresh
worker runs the 1-worker jobs; each configuration gets one warm-up job, then
``--runs`` timed jobs (worker-side time: started -> finished). Reports medians
and the ratio measured in this run.

    .venv/bin/python bench/bench_service.py [--photos DIR] [--count N] [--runs 3] [--size 1024]

Writes ``service.json`` and ``service.md`` to ``--out`` (default ``bench/report``).
``--quick``: the first 100 photos, 512 px, no warm-up job, 1 timed run.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from common import (
    REPO,
    SHARED,
    code_line,
    code_version,
    log,
    machine,
    machine_line,
    summary,
    write_json,
)

DEFAULT_PHOTOS = SHARED / "data" / "dev" / "library"
DEFAULT_TARGET = SHARED / "data" / "dev" / "targets" / "skimage__astronaut.png"


def start_workers(env: dict[str, str], count: int, logs: Path) -> list[subprocess.Popen]:
    start = time.perf_counter()
    workers = []
    for i in range(count):
        out = open(logs / f"worker{i}-{time.time_ns()}.log", "wb")  # noqa: SIM115
        workers.append(subprocess.Popen(
            [sys.executable, "-m", "worker.cli", "worker", "--concurrency", "1"],
            env=env, stdout=out, stderr=subprocess.STDOUT, cwd=REPO))
        workers[-1].log = Path(out.name)  # type: ignore[attr-defined]
    deadline = time.monotonic() + 60
    while not all(b" ready." in w.log.read_bytes() for w in workers):  # type: ignore[attr-defined]
        if time.monotonic() > deadline:
            raise TimeoutError("workers did not start")
        time.sleep(0.2)
    log(f"{count} worker(s) ready in {time.perf_counter() - start:.1f} s")
    return workers


def stop_workers(workers: list[subprocess.Popen]) -> None:
    start = time.perf_counter()
    for worker in workers:
        worker.send_signal(signal.SIGTERM)
    for worker in workers:
        worker.wait(60)
    log(f"{len(workers)} worker(s) stopped in {time.perf_counter() - start:.1f} s")


def wait_job(api, job_id: str, posted: float, timeout: float = 600
             ) -> tuple[dict[str, Any], float | None]:
    """The job once it has ended, and the seconds from ``posted`` (``perf_counter``) until
    its first pass showed in the job's JSON (polled every 50 ms; None if it showed none)."""
    deadline = time.monotonic() + timeout
    first = None
    while time.monotonic() < deadline:
        job = api.get(f"/collages/{job_id}").json()
        if first is None and job.get("passes"):
            first = time.perf_counter() - posted
        if job["state"] in ("succeeded", "failed", "cancelled"):
            return job, first
        time.sleep(0.05)
    raise TimeoutError(job_id)


def seconds(job: dict[str, Any]) -> float:
    from datetime import datetime

    started = datetime.fromisoformat(job["started_at"])
    finished = datetime.fromisoformat(job["finished_at"])
    return (finished - started).total_seconds()


def run_jobs(api, label: str, *, library: str, target: tuple[str, bytes], size: int,
             runs: int, warmup: bool) -> dict[str, Any]:
    """A warm-up job (if ``warmup``), then ``runs`` timed jobs on the running workers."""
    times, chunks, stages, firsts, dones = [], [], [], [], []
    for run in range(0 if warmup else 1, runs + 1):
        posted = time.perf_counter()
        job = api.post("/collages", data={
            "library_id": library, "seed": str(run), "params": json.dumps({"size": size})},
            files={"target": (*target, "image/png")}).json()
        done, first = wait_job(api, job["id"], posted)
        if done["state"] != "succeeded":
            raise RuntimeError(done["error"])
        after = time.perf_counter() - posted
        if first is None:
            raise RuntimeError(f"job {job['id']} succeeded without a pass in its JSON")
        log(f"{label}: job {run} first pass {first:.2f} s, done {after:.1f} s after it was "
            "posted" + (" (warm-up)" if run == 0 else ""))
        if run == 0:
            continue  # warm-up: opens the library, fills feature caches
        firsts.append(first)
        dones.append(after)
        times.append(seconds(done))
        plan = api.get(done["urls"]["plan"]).json()
        chunks.append(plan["matching"]["chunks_by_worker"])
        stages.append(done["timings"])
        log(f"{label}: job {run} {times[-1]:.2f} s, chunks {chunks[-1]}, stages {stages[-1]}")
    return {"seconds": summary(times), "chunks_by_worker": chunks, "stages": stages,
            "first_pass_after_post": summary(firsts), "done_after_post": summary(dones)}


def render_markdown(report: dict[str, Any]) -> str:
    """The headline table: job time and its main stages per worker count (medians)."""
    lines = [
        "# One collage job on 1 vs 2 workers",
        "",
        f"- Machine: {machine_line(report['machine'])}",
        f"- Code: {code_line(report['code'])}",
        f"- Command: `{report['command']}`",
        f"- {report['photos']['indexed']} photos (indexed by 2 workers in "
        f"{report['index_s']:.1f} s), target `{report['target']}`, {report['size']} px, "
        f"default parameters; worker-side job time (started -> finished), median (min-max) "
        f"of {report['runs']}"
        + (" after a warm-up job" if report["warmup"] else " **without a warm-up job**")
        + " (the 2 workers indexed the library first; the 1 worker is fresh)",
        "",
        "| workers | job (s) | first pass after POST (s) | done after POST (s) | "
        "matching (s) | compositing (s) | chunks per worker (last job) |",
        "|---|---|---|---|---|---|---|",
    ]
    for label, job in report["jobs"].items():
        sec, first, done = job["seconds"], job["first_pass_after_post"], job["done_after_post"]
        stage = {k: statistics.median(s.get(k, 0.0) for s in job["stages"])
                 for k in ("matching", "compositing")}
        chunks = " / ".join(str(c) for c in job["chunks_by_worker"][-1].values())
        lines.append(f"| {label} | {sec['median']:.2f} ({sec['min']:.2f}-{sec['max']:.2f}) | "
                     f"{first['median']:.2f} | {done['median']:.2f} | "
                     f"{stage['matching']:.2f} | {stage['compositing']:.2f} | {chunks} |")
    lines += ["", f"Speed-up 2 vs 1 workers: {report['speedup']:.2f}x.", ""]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--photos", type=Path, default=DEFAULT_PHOTOS)
    parser.add_argument("--target", type=Path, default=DEFAULT_TARGET)
    parser.add_argument("--count", type=int, default=None, help="the first N photos (by name)")
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--size", type=int, default=1024)
    parser.add_argument("--quick", action="store_true",
                        help="100 photos, 512 px, no warm-up, 1 run")
    parser.add_argument("--broker", default="redis://127.0.0.1:6379/14")
    parser.add_argument("--out", type=Path, default=REPO / "bench" / "report")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    warmup = not args.quick
    if args.quick:
        args.count, args.runs, args.size = args.count or 100, 1, 512
    if not args.photos.is_dir() or not args.target.is_file():
        log(f"bench_service: skipped, no {args.photos} or {args.target}")
        return 0

    import redis
    from fastapi.testclient import TestClient

    from backend.db.migrate import upgrade
    from backend.main import create_app
    from backend.settings import Settings

    report: dict[str, Any] = {"machine": machine(), "code": code_version(),
                              "command": " ".join(["python", *sys.argv]),
                              "target": args.target.name, "size": args.size, "runs": args.runs,
                              "warmup": warmup}
    log(machine_line(report["machine"]))
    redis.Redis.from_url(args.broker).flushdb()
    with tempfile.TemporaryDirectory(prefix="bench-service-") as tmp:
        root = Path(tmp)
        settings = Settings(data_dir=root / "data", database_url=f"sqlite:///{root}/db.sqlite",
                            broker_url=args.broker, sample_library=False)
        upgrade(settings.resolved_database_url)
        env = {k: v for k, v in os.environ.items() if not k.startswith("PHOTOCOLLAGE_")}
        env.update(PHOTOCOLLAGE_DATA_DIR=str(settings.data_dir),
                   PHOTOCOLLAGE_DATABASE_URL=settings.resolved_database_url,
                   PHOTOCOLLAGE_BROKER_URL=args.broker)
        with TestClient(create_app(settings)) as api:
            signed = api.post("/auth/signup", json={"email": "bench@example.com",
                                                    "password": "benchmark password"}).json()
            token = api.post("/tokens", json={"name": "bench"},
                             headers={"X-CSRF-Token": signed["csrf_token"]}).json()["token"]
            api.cookies.clear()
            api.headers["Authorization"] = f"Bearer {token}"
            library = api.post("/libraries", json={"name": "bench"}).json()["id"]
            photos = sorted(p for p in args.photos.iterdir() if p.is_file())[:args.count]
            for i in range(0, len(photos), 50):
                files = [("files", (p.name, p.read_bytes(), "application/octet-stream"))
                         for p in photos[i:i + 50]]
                api.post(f"/libraries/{library}/images", files=files)
            target = (args.target.name, args.target.read_bytes())
            jobs = {"library": library, "target": target, "size": args.size,
                    "runs": args.runs, "warmup": warmup}
            workers = start_workers(env, 2, root)
            try:  # the 2 workers that index the library then run the 2-worker jobs
                t0 = time.perf_counter()
                while api.get(f"/libraries/{library}").json()["states"]["pending"]:
                    time.sleep(0.2)
                report["index_s"] = time.perf_counter() - t0
                report["photos"] = api.get(f"/libraries/{library}").json()["states"]
                on_two = run_jobs(api, "2 workers", **jobs)
            finally:
                stop_workers(workers)
            workers = start_workers(env, 1, root)
            try:
                on_one = run_jobs(api, "1 worker", **jobs)
            finally:
                stop_workers(workers)
            results = {"1 worker": on_one, "2 workers": on_two}
            report["jobs"] = results
            report["speedup"] = (results["1 worker"]["seconds"]["median"]
                                 / results["2 workers"]["seconds"]["median"])
    one, two = (report["jobs"][k]["seconds"]["median"] for k in ("1 worker", "2 workers"))
    log(f"{args.size} px, {report['photos']['indexed']} photos: 1 worker {one:.2f} s, "
        f"2 workers {two:.2f} s (median of {args.runs}); speed-up x{report['speedup']:.2f}")
    write_json(args.out / "service.json", report)
    (args.out / "service.md").write_text(render_markdown(report))
    if args.json:
        print(json.dumps(report, indent=1, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
