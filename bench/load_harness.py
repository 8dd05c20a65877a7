"""What the load scripts (``bench/load_*.py``) share: the scaled-out service on loopback,
accounts and libraries through the API, an open-loop request schedule, process memory
and CPU from ``/proc``, and the report files.

The service is docker-compose.yml's, run directly as the integration tests run it:
``photocollage migrate``, ``photocollage api`` (uvicorn, one process) and
``photocollage worker --concurrency 2`` (one Celery worker, 2 pool processes) on the
local Redis (a database of its own, flushed before and after) and a throwaway schema
of the local PostgreSQL (the tests' ``throwaway_schema``, dropped afterwards), with a
fresh data directory.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

import httpx
from common import REPO, SHARED, code_line, code_version, dump_json, log, machine_line, write_json

sys.path.insert(0, str(REPO))  # the tests' helpers: worker processes, ports, a PG schema
from tests.integration.conftest import throwaway_schema  # noqa: E402
from tests.integration.workers import CeleryWorker, children, free_port, wait_for  # noqa: E402

DEV_PHOTOS = SHARED / "data" / "dev" / "library"
DEV_TARGET = SHARED / "data" / "dev" / "targets" / "skimage__astronaut.png"
BROKER = "redis://127.0.0.1:6379/13"
DATABASE = "postgresql+psycopg://postgres@127.0.0.1:5432/test"
PASSWORD = "benchmark password"
REPORTS = REPO / "bench" / "report"


def add_service_arguments(parser: Any) -> None:
    parser.add_argument("--photos", type=Path, default=DEV_PHOTOS,
                        help="photo folder (default: the dev set; scikit-image's photos when "
                        "it is missing)")
    parser.add_argument("--broker", default=BROKER, help="Redis URL (its database is flushed)")
    parser.add_argument("--database", default=DATABASE,
                        help="PostgreSQL URL (a throwaway schema is made in it)")
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--json", action="store_true", help="print the report as JSON")
    parser.add_argument("--out", type=Path, default=REPORTS)


def unavailable(args: Any) -> str | None:
    """Why the load cannot run (Redis or PostgreSQL does not answer), or None."""
    import redis
    import sqlalchemy as sa

    try:
        redis.Redis.from_url(args.broker, socket_connect_timeout=2).ping()
    except redis.RedisError as exc:
        return f"Redis at {args.broker} does not answer ({exc})"
    engine = sa.create_engine(args.database, connect_args={"connect_timeout": 3})
    try:
        with engine.connect() as connection:
            connection.execute(sa.text("select 1"))
    except sa.exc.SQLAlchemyError as exc:
        return f"PostgreSQL at {args.database} does not answer ({type(exc).__name__})"
    finally:
        engine.dispose()
    return None


def photo_set(folder: Path, work: Path) -> tuple[list[Path], Path, str]:
    """The photos, a target and what the photos are: the dev set and its astronaut, else
    scikit-image's photos with crops and mirrors (``photocollage demo``'s library)."""
    if folder.is_dir() and any(folder.iterdir()):
        photos = sorted(p for p in folder.iterdir() if p.is_file())
        target = DEV_TARGET if DEV_TARGET.is_file() else photos[0]
        return photos, target, f"`{folder}` ({len(photos)} photos)"
    from worker.engine import cli as engine_cli

    photos = sorted(engine_cli.demo_library(work / "sample-photos").values())
    target = engine_cli.demo_sources()[engine_cli.DEMO_TARGET]
    return photos, target, (f"{folder} is missing: scikit-image's photos, crops and mirrors "
                            f"({len(photos)})")


@dataclass
class Service:
    url: str
    api: subprocess.Popen
    worker: CeleryWorker | None
    root: Path
    env: dict[str, str]
    #: 5xx answers and tracebacks in the logs, filled in when the service stops
    problems: dict[str, Any] = field(default_factory=dict)

    def worker_pids(self) -> list[int]:
        """The Celery main process and everything it started (its pool processes)."""
        if self.worker is None:
            return []
        pids = [self.worker.process.pid]
        for pid in pids:
            pids += children(pid)
        return pids

    def logs(self) -> dict[str, Path]:
        return {"api": self.root / "api.log", "worker": self.root / "worker.log"}


@contextlib.contextmanager
def running_service(args: Any, *, workers: int = 2, **settings: str) -> Iterator[Service]:
    """The API and (``workers`` > 0) a worker with that many processes; ``settings`` are
    ``PHOTOCOLLAGE_*`` values (``quota_jobs="5"``). Logs are scanned at the end
    (:func:`log_problems`), before the folder goes."""
    import redis

    broker = redis.Redis.from_url(args.broker)
    broker.flushdb()
    with (tempfile.TemporaryDirectory(prefix="bench-load-") as tmp,
          throwaway_schema(args.database) as database):
        root = Path(tmp)
        env = {k: v for k, v in os.environ.items() if not k.startswith("PHOTOCOLLAGE_")}
        env.update(PHOTOCOLLAGE_DATA_DIR=str(root / "data"), PHOTOCOLLAGE_DATABASE_URL=database,
                   PHOTOCOLLAGE_BROKER_URL=args.broker, PHOTOCOLLAGE_SAMPLE_LIBRARY="false")
        env.update({f"PHOTOCOLLAGE_{k.upper()}": str(v) for k, v in settings.items()})
        subprocess.run([sys.executable, "-m", "worker.cli", "migrate"], env=env, cwd=root,
                       check=True, capture_output=True, timeout=120)
        port = free_port()
        with open(root / "api.log", "wb") as out:
            api = subprocess.Popen([sys.executable, "-m", "worker.cli", "api", "--port",
                                    str(port)], env=env, cwd=root, stdout=out,
                                   stderr=subprocess.STDOUT, start_new_session=True)
        worker = None
        service = Service(f"http://127.0.0.1:{port}", api, None, root, env)
        try:
            wait_for(lambda: _healthy(service.url), timeout=60, what="the API")
            if workers:
                worker = service.worker = CeleryWorker(env, root / "worker.log",
                                                       concurrency=workers)
                worker.wait_ready()
            yield service
        finally:
            if worker is not None:
                worker.stop()
            api.terminate()
            try:
                api.wait(30)
            except subprocess.TimeoutExpired:
                api.kill()
                api.wait(10)
            service.problems = log_problems(service)
            broker.flushdb()
            broker.close()


def _healthy(url: str) -> bool:
    try:
        return httpx.get(f"{url}/health", timeout=2).status_code == 200
    except httpx.TransportError:
        return False


_CHAINED = ("Traceback (most recent call last)", "The above exception",
            "During handling of the above exception")


def tracebacks(text: str) -> list[list[str]]:
    """The tracebacks in a log, each with its chained ones, as lists of lines."""
    lines, blocks, i = text.splitlines(), [], 0
    while i < len(lines):
        if not lines[i].startswith(_CHAINED[0]):
            i += 1
            continue
        block = [lines[i]]
        i += 1
        while i < len(lines):
            line = lines[i]
            block.append(line)
            i += 1
            if line.startswith((" ", "\t", *_CHAINED)) or not line.strip():
                continue
            following = next((x for x in lines[i:i + 3] if x.strip()), "")
            if not following.startswith(_CHAINED):
                break  # the exception line, and no chained traceback after it
        blocks.append(block)
    return blocks


def log_problems(service: Service) -> dict[str, Any]:
    """5xx answers in the API's access log and tracebacks in both logs (counted by their
    exception line, the first kept whole), so that a bug found under load is reported,
    not lost with the temporary folder."""
    found: dict[str, Any] = {}
    for name, path in service.logs().items():
        if not path.exists():
            continue
        text = path.read_text(errors="replace")
        server_errors = [line for line in text.splitlines()
                         if "HTTP/1.1\" 5" in line]
        blocks = tracebacks(text)
        exceptions: dict[str, int] = {}
        for block in blocks:
            exceptions[block[-1][:300]] = exceptions.get(block[-1][:300], 0) + 1
        entry: dict[str, Any] = {"5xx": len(server_errors), "tracebacks": len(blocks),
                                 "exceptions": exceptions}
        if server_errors:
            entry["first_5xx"] = server_errors[0]
        if blocks:
            entry["first_traceback"] = "\n".join(blocks[0])
        found[name] = entry
    return found


# --------------------------------------------------------------------------- API calls


def account(url: str, email: str) -> dict[str, str]:
    """Sign up ``email`` and return the headers of an API token of it."""
    with httpx.Client(base_url=url, timeout=30) as client:
        signed = client.post("/auth/signup", json={"email": email, "password": PASSWORD})
        signed.raise_for_status()
        token = client.post("/tokens", json={"name": "load"},
                            headers={"X-CSRF-Token": signed.json()["csrf_token"]})
        token.raise_for_status()
    return {"Authorization": f"Bearer {token.json()['token']}"}


def upload_photos(client: httpx.Client, library_id: str, photos: Sequence[Path],
                  batch: int = 50) -> int:
    """Upload ``photos`` in requests of ``batch``; the number accepted."""
    accepted = 0
    for i in range(0, len(photos), batch):
        files = [("files", (p.name, p.read_bytes(), "application/octet-stream"))
                 for p in photos[i:i + batch]]
        answer = client.post(f"/libraries/{library_id}/images", files=files)
        answer.raise_for_status()
        accepted += answer.json()["accepted"]
    return accepted


def wait_indexed(client: httpx.Client, library_id: str, *, timeout: float = 600,
                 interval: float = 0.25) -> dict[str, int]:
    """The library's photo states once none is pending."""
    deadline = time.monotonic() + timeout
    while True:
        states = client.get(f"/libraries/{library_id}").json()["states"]
        if not states.get("pending"):
            return states
        if time.monotonic() > deadline:
            msg = f"library {library_id} still has {states['pending']} pending photos"
            raise TimeoutError(msg)
        time.sleep(interval)


def library_with_photos(url: str, headers: Mapping[str, str], name: str,
                        photos: Sequence[Path], *, team_id: str | None = None) -> str:
    with httpx.Client(base_url=url, headers=dict(headers), timeout=120) as client:
        created = client.post("/libraries", json={"name": name, "team_id": team_id})
        created.raise_for_status()
        library = created.json()["id"]
        upload_photos(client, library, photos)
    return library


def upload_target(url: str, headers: Mapping[str, str], target: Path) -> str:
    with httpx.Client(base_url=url, headers=dict(headers), timeout=60) as client:
        answer = client.post("/targets", files={"file": (target.name, target.read_bytes())})
        answer.raise_for_status()
        return answer.json()["id"]


# --------------------------------------------------------------------------- load


@dataclass
class Sample:
    at: float  #: scheduled send time, seconds after the schedule's start
    latency: float  #: seconds from the scheduled send time to the whole answer
    late: float  #: how late the client sent it (its own lag, included in ``latency``)
    status: int | str  #: HTTP status or the exception's name


class Reader:
    """GET over keep-alive HTTP/1.1 connections to the service, at most ``connections``
    at once (a request waits for a free one). A few lines of asyncio streams instead of
    httpx: httpx's pool slows down with each request waiting in it, so a client with
    thousands waiting (a stalled server) would measure itself, not the server."""

    def __init__(self, url: str, connections: int = 256) -> None:
        parts = urlsplit(url)
        self.host, self.port = parts.hostname or "127.0.0.1", parts.port or 80
        self.idle: list[tuple[asyncio.StreamReader, asyncio.StreamWriter]] = []
        self.slots = asyncio.Semaphore(connections)
        self.opened = 0

    async def get(self, path: str, headers: Mapping[str, str]) -> int:
        """The status of GET ``path`` (the body is read and dropped)."""
        head = "".join(f"{k}: {v}\r\n" for k, v in headers.items())
        request = f"GET {path} HTTP/1.1\r\nHost: {self.host}\r\n{head}\r\n".encode()
        async with self.slots:
            for fresh in (False, True):  # an idle connection the server closed: a new one
                if self.idle and not fresh:
                    reader, writer = self.idle.pop()
                else:
                    reader, writer = await asyncio.open_connection(self.host, self.port)
                    self.opened += 1
                try:
                    writer.write(request)
                    status_line = await reader.readline()
                    if not status_line and not fresh:
                        writer.close()
                        continue
                    status, keep = await self._read_rest(status_line, reader)
                except BaseException:
                    writer.close()
                    raise
                if keep:
                    self.idle.append((reader, writer))
                else:
                    writer.close()
                return status
        raise ConnectionError("the server closed the connection")  # pragma: no cover

    @staticmethod
    async def _read_rest(status_line: bytes, reader: asyncio.StreamReader
                         ) -> tuple[int, bool]:
        status = int(status_line.split()[1])
        fields: dict[str, str] = {}
        while (line := await reader.readline()) not in (b"\r\n", b""):
            key, _, value = line.decode("latin-1").partition(":")
            fields[key.strip().lower()] = value.strip().lower()
        if "content-length" in fields:
            await reader.readexactly(int(fields["content-length"]))
        elif fields.get("transfer-encoding") == "chunked":
            while size := int((await reader.readline()).split(b";")[0], 16):
                await reader.readexactly(size + 2)
            await reader.readline()
        return status, fields.get("connection") != "close"

    def close(self) -> None:
        for _, writer in self.idle:
            writer.close()
        self.idle.clear()


async def open_loop(reader: Reader, request: Callable[[int], tuple[str, Mapping[str, str]]],
                    rate: float, duration: float, *, stop: asyncio.Event | None = None,
                    timeout: float = 10.0) -> list[Sample]:
    """GET ``request(i) -> (path, headers)`` at ``rate`` per second for ``duration``
    seconds (or until ``stop``), whatever the answers: the i-th is due at ``i / rate``
    and its latency counts from then, so a slow answer delays no later request and
    a stalled server is charged for all the waiting (no coordinated omission). A
    request not answered ``timeout`` seconds after it was due is an error."""
    loop = asyncio.get_running_loop()
    start = loop.time() + 0.05
    samples: list[Sample] = []

    async def one(i: int, due: float, late: float) -> None:
        path, headers = request(i)
        try:
            status: int | str = await asyncio.wait_for(reader.get(path, headers),
                                                       due + timeout - loop.time())
        except (OSError, ValueError, IndexError, asyncio.IncompleteReadError,
                TimeoutError) as exc:
            status = type(exc).__name__
        samples.append(Sample(due - start, loop.time() - due, late, status))

    tasks = []
    for i in range(math.ceil(rate * duration)):
        due = start + i / rate
        if due > loop.time():
            await asyncio.sleep(due - loop.time())
        if stop is not None and stop.is_set():
            break
        tasks.append(asyncio.create_task(one(i, due, loop.time() - due)))
    await asyncio.gather(*tasks)
    return samples


def percentile(values: Sequence[float], q: float) -> float:
    """The ``q``-th percentile (0-100), nearest rank: a value that was measured."""
    ordered = sorted(values)
    return ordered[max(0, math.ceil(q / 100 * len(ordered)) - 1)]


def latency_summary(samples: Sequence[Sample]) -> dict[str, Any]:
    """Percentiles in milliseconds over every request (failed ones at their latency),
    the errors by kind, the client's own lag."""
    if not samples:
        return {"requests": 0}
    ms = [s.latency * 1000 for s in samples]
    errors: dict[str, int] = {}
    for s in samples:
        if s.status != 200:
            errors[str(s.status)] = errors.get(str(s.status), 0) + 1
    span = max(s.at for s in samples) - min(s.at for s in samples)
    return {"requests": len(samples), "rate_per_s": (len(samples) - 1) / span if span else 0,
            "p50_ms": percentile(ms, 50), "p95_ms": percentile(ms, 95),
            "p99_ms": percentile(ms, 99), "max_ms": max(ms), "errors": errors,
            "client_late_p99_ms": percentile([s.late * 1000 for s in samples], 99)}


def latency_row(summary: Mapping[str, Any]) -> str:
    if not summary.get("requests"):
        return "| 0 | | | | | | |"
    errors = ", ".join(f"{k}: {v}" for k, v in summary["errors"].items()) or "none"
    return (f"| {summary['requests']} | {summary['rate_per_s']:.1f} | {summary['p50_ms']:.1f} "
            f"| {summary['p95_ms']:.1f} | {summary['p99_ms']:.1f} | {summary['max_ms']:.1f} "
            f"| {errors} |")


LATENCY_HEADER = ("| requests | rate/s | p50 ms | p95 ms | p99 ms | max ms | errors |\n"
                  "|---:|---:|---:|---:|---:|---:|---|")


# --------------------------------------------------------------------------- processes


def _status(pid: int) -> dict[str, int]:
    values = {}
    with contextlib.suppress(OSError):
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            key, _, rest = line.partition(":")
            if key in ("VmRSS", "VmHWM"):
                values[key] = int(rest.split()[0]) * 1024
    return values


def rss_bytes(pid: int) -> int:
    return _status(pid).get("VmRSS", 0)


def peak_rss(pid: int) -> int:
    """``VmHWM``: the peak RSS since start or :func:`reset_peak`."""
    return _status(pid).get("VmHWM", 0)


def reset_peak(pid: int) -> bool:
    """Reset ``VmHWM`` of ``pid`` to its current RSS (``/proc/<pid>/clear_refs``)."""
    try:
        Path(f"/proc/{pid}/clear_refs").write_text("5")
    except OSError:
        return False
    return True


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of ``pid`` so far (``/proc/<pid>/stat``)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def machine_busy_seconds() -> float:
    """CPU seconds spent by everything on the machine so far (``/proc/stat``, not idle)."""
    fields = [int(v) for v in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
    return (sum(fields[:8]) - fields[3] - fields[4]) / os.sysconf("SC_CLK_TCK")


class CpuMeter:
    """CPU used by the API, the worker processes, this load generator and everything
    else on the (shared) machine over a window."""

    def __init__(self, service: Service) -> None:
        self.service = service
        self.start = self._now()

    def _now(self) -> dict[str, float]:
        own = os.times()
        api = self.service.api.pid
        ours = {"api": sum(cpu_seconds(p) for p in (api, *children(api))),  # + its workers
                "workers": sum(cpu_seconds(p) for p in self.service.worker_pids()),
                "load generator": own.user + own.system}
        return {"wall": time.monotonic(), **ours,
                "other processes": machine_busy_seconds() - sum(ours.values())}

    def cores(self) -> dict[str, float]:
        """Cores used on average by each since the meter started."""
        end = self._now()
        wall = end["wall"] - self.start["wall"]
        return {k: (end[k] - self.start[k]) / wall for k in end if k != "wall"}


def cpu_line(cores: Mapping[str, float]) -> str:
    return ", ".join(f"{name} {value:.2f}" for name, value in cores.items())


# --------------------------------------------------------------------------- reports


def header_lines(header: Mapping[str, Any]) -> list[str]:
    return [f"Machine: {machine_line(header['machine'])}.", "",
            f"Code: {code_line(header['code_at_start'])}.", "",
            f"Command: `{header['command']}`.", ""]


def problems_lines(problems: Mapping[str, Any]) -> list[str]:
    lines = ["## Server errors in the logs", ""]
    for name, found in problems.items():
        lines.append(f"- {name}: {found['5xx']} answers 5xx, {found['tracebacks']} tracebacks")
        if "first_5xx" in found:
            lines.append(f"  - first 5xx: `{found['first_5xx'].strip()}`")
        for exception, count in found["exceptions"].items():
            lines.append(f"  - {count} x `{exception}`")
    for name, found in problems.items():
        if "first_traceback" in found:
            ours = _our_frames(found["first_traceback"].splitlines())
            lines += ["", f"First traceback in the {name} log (frames in our code and the "
                      "exception lines; the whole of it is in the JSON report):", "", "```",
                      *ours, "```"]
    return lines


def _our_frames(lines: list[str]) -> list[str]:
    """The exception lines of a traceback and its frames in backend/ or worker/ (each with
    its source line)."""
    ours = []
    for i, line in enumerate(lines):
        if not line.startswith(" "):
            ours.append(line)
        elif line.lstrip().startswith("File") and str(REPO) in line and "/.venv/" not in line:
            ours += lines[i:i + 2]
    return ours


def finish_report(name: str, report: dict[str, Any], markdown: list[str], args: Any) -> None:
    """Write ``<name>.md`` and ``<name>.json`` to ``args.out``; print one of them."""
    report["code_at_end"] = code_version()
    if report["code_at_end"]["newest_source_mtime"] != report["code_at_start"][
            "newest_source_mtime"]:
        markdown += ["", "Note: backend/ or worker/ changed while this ran."]
    text = "\n".join(markdown) + "\n"
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / f"{name}.md").write_text(text)
    write_json(args.out / f"{name}.json", report)
    if args.json:
        dump_json(report)
    else:
        print(text)
    log(f"{name}: wrote {args.out / name}.md and .json")
