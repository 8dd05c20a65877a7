"""One collage job through the service on 1 worker process vs 2 worker processes.

Real components: the API in-process (httpx), Redis as the broker, SQLite as the
database, ``photocollage worker`` subprocesses. A pass's matching fans out as
``match_chunk`` tasks (worker/fanout.py), so a second worker should shorten a
job. Each configuration gets fresh workers, one warm-up job, then ``--runs``
timed jobs (worker-side time: started -> finished). Reports medians and the
ratio measured in this run.

    .venv/bin/python bench/bench_service.py [--photos DIR] [--runs 3] [--size 1024]
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from common import REPO, SHARED, code_version, log, machine, machine_line, summary, write_json

DEFAULT_PHOTOS = SHARED / "data" / "dev" / "library"
DEFAULT_TARGET = SHARED / "data" / "dev" / "targets" / "skimage__astronaut.png"


def start_workers(env: dict[str, str], count: int, logs: Path) -> list[subprocess.Popen]:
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
    return workers


def stop_workers(workers: list[subprocess.Popen]) -> None:
    for worker in workers:
        worker.send_signal(signal.SIGTERM)
    for worker in workers:
        worker.wait(60)


def wait_job(api, job_id: str, timeout: float = 600) -> dict[str, Any]:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        job = api.get(f"/collages/{job_id}").json()
        if job["state"] in ("succeeded", "failed", "cancelled"):
            return job
        time.sleep(0.1)
    raise TimeoutError(job_id)


def seconds(job: dict[str, Any]) -> float:
    from datetime import datetime

    started = datetime.fromisoformat(job["started_at"])
    finished = datetime.fromisoformat(job["finished_at"])
    return (finished - started).total_seconds()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--photos", type=Path, default=DEFAULT_PHOTOS)
    parser.add_argument("--target", type=Path, default=DEFAULT_TARGET)
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--size", type=int, default=1024)
    parser.add_argument("--quick", action="store_true", help="1 timed run, 768 px")
    parser.add_argument("--broker", default="redis://127.0.0.1:6379/14")
    parser.add_argument("--out", type=Path, default=REPO / "bench" / "report")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    if args.quick:
        args.runs, args.size = 1, 768
    if not args.photos.is_dir() or not args.target.is_file():
        log(f"bench_service: skipped, no {args.photos} or {args.target}")
        return 0

    import redis
    from fastapi.testclient import TestClient

    from backend.db.migrate import upgrade
    from backend.main import create_app
    from backend.settings import Settings

    report: dict[str, Any] = {"machine": machine(), "code": code_version(),
                              "size": args.size, "runs": args.runs}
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
            photos = sorted(p for p in args.photos.iterdir() if p.is_file())
            for i in range(0, len(photos), 50):
                files = [("files", (p.name, p.read_bytes(), "application/octet-stream"))
                         for p in photos[i:i + 50]]
                api.post(f"/libraries/{library}/images", files=files)
            workers = start_workers(env, 2, root)
            t0 = time.perf_counter()
            while api.get(f"/libraries/{library}").json()["states"]["pending"]:
                time.sleep(0.2)
            report["index_s"] = time.perf_counter() - t0
            report["photos"] = api.get(f"/libraries/{library}").json()["states"]
            stop_workers(workers)
            target = args.target.read_bytes()
            results: dict[str, Any] = {}
            for label, count in (("1 worker", 1), ("2 workers", 2)):
                workers = start_workers(env, count, root)
                times, chunks, stages = [], [], []
                try:
                    for run in range(args.runs + 1):
                        job = api.post("/collages", data={
                            "library_id": library, "seed": str(run),
                            "params": json.dumps({"size": args.size})},
                            files={"target": (args.target.name, target, "image/png")}).json()
                        done = wait_job(api, job["id"])
                        if done["state"] != "succeeded":
                            raise RuntimeError(done["error"])
                        if run == 0:
                            continue  # warm-up: opens the library, fills feature caches
                        times.append(seconds(done))
                        plan = api.get(done["urls"]["plan"]).json()
                        chunks.append(plan["matching"]["chunks_by_worker"])
                        stages.append(done["timings"])
                        log(f"{label}: job {run} {times[-1]:.2f} s, chunks {chunks[-1]}, "
                            f"stages {stages[-1]}")
                finally:
                    stop_workers(workers)
                results[label] = {"seconds": summary(times), "chunks_by_worker": chunks,
                                  "stages": stages}
            report["jobs"] = results
            report["speedup"] = (results["1 worker"]["seconds"]["median"]
                                 / results["2 workers"]["seconds"]["median"])
    one, two = (report["jobs"][k]["seconds"]["median"] for k in ("1 worker", "2 workers"))
    log(f"{args.size} px, {report['photos']['indexed']} photos: 1 worker {one:.2f} s, "
        f"2 workers {two:.2f} s (median of {args.runs}); speed-up x{report['speedup']:.2f}")
    write_json(args.out / "service.json", report)
    if args.json:
        print(json.dumps(report, indent=1, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
