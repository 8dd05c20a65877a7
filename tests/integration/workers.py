"""Real Celery worker processes for integration tests (no eager mode)."""

from __future__ import annotations

import itertools
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path

#: Workers of the tests make no deep-zoom pyramid after a collage unless a test asks
#: (``zoom_size``): an extra print job would take a job slot and the CPU.
ZOOM_SIZE_DEFAULT = "0"


def service_env(settings, **extra: str) -> dict[str, str]:
    """The environment that configures a worker like ``settings``."""
    env = dict(os.environ)
    env.update({
        "PHOTOCOLLAGE_DATA_DIR": str(settings.data_dir),
        "PHOTOCOLLAGE_DATABASE_URL": settings.resolved_database_url,
        "PHOTOCOLLAGE_BROKER_URL": settings.resolved_broker_url,
        "PHOTOCOLLAGE_JOB_LEASE_SECONDS": str(settings.job_lease_seconds),
        "PHOTOCOLLAGE_MATCH_CHUNKS": str(settings.match_chunks),
    })
    env.setdefault("PHOTOCOLLAGE_ZOOM_SIZE", ZOOM_SIZE_DEFAULT)
    env.update(extra)
    return env


class CeleryWorker:
    """``celery -A worker.celery_app worker`` in a subprocess, logging to a file."""

    def __init__(self, env: Mapping[str, str], log: Path, *, concurrency: int = 2) -> None:
        self.log = log
        # exactly what docker-compose's worker service runs
        command = [sys.executable, "-m", "worker.cli", "worker", "--concurrency",
                   str(concurrency)]
        self._log_file = open(log, "ab")  # noqa: SIM115 - closed in stop()
        self.process = subprocess.Popen(command, env=dict(env), stdout=self._log_file,
                                        stderr=subprocess.STDOUT, start_new_session=True)

    def wait_ready(self, timeout: float = 60.0) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.process.poll() is not None:
                raise RuntimeError(f"the worker exited: {self.log.read_text()[-3000:]}")
            if b" ready." in self.log.read_bytes():
                return
            time.sleep(0.2)
        raise TimeoutError(f"the worker did not start: {self.log.read_text()[-3000:]}")

    def kill(self, pid: int) -> bool:
        """SIGKILL pool process ``pid`` (the main process replaces it); False if not ours."""
        if pid not in children(self.process.pid):
            return False
        os.kill(pid, signal.SIGKILL)
        return True

    def stop(self) -> None:
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
            try:
                self.process.wait(30)
            except subprocess.TimeoutExpired:
                os.killpg(self.process.pid, signal.SIGKILL)
                self.process.wait(10)
        self._log_file.close()


def free_port() -> int:
    import socket

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def start_serve(data_dir: Path, port: int, log: Path | None, **env_extra: str
                ) -> subprocess.Popen:
    """``photocollage serve`` in its own session, on the embedded default (no
    PHOTOCOLLAGE_* from the caller's environment but ``env_extra``)."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("PHOTOCOLLAGE_")}
    env.update({f"PHOTOCOLLAGE_{k.upper()}": v for k, v in env_extra.items()})
    env.setdefault("PHOTOCOLLAGE_ZOOM_SIZE", ZOOM_SIZE_DEFAULT)
    out = open(log, "wb") if log else subprocess.DEVNULL  # noqa: SIM115 - closed below
    try:
        return subprocess.Popen(
            [sys.executable, "-m", "worker.cli", "serve", "--data-dir", str(data_dir),
             "--port", str(port)], env=env, stdout=out, stderr=subprocess.STDOUT,
            cwd=Path(__file__).resolve().parents[2], start_new_session=True)
    finally:
        if log:
            out.close()


def iter_sse(lines: Iterable[str]) -> Iterator[tuple[int, str, dict]]:
    """``(id, event, data)`` of each server-sent event in ``lines``, as they come."""
    current: dict = {}
    for line in lines:
        if line.startswith("id: "):
            current["id"] = int(line[4:])
        elif line.startswith("event: "):
            current["event"] = line[7:]
        elif line.startswith("data: "):
            current["data"] = json.loads(line[6:])
        elif not line and "id" in current:
            yield current["id"], current["event"], current["data"]
            current = {}


def parse_sse(lines: Iterable[str], *, stop_after: int | None = None
              ) -> list[tuple[int, str, dict]]:
    """Every server-sent event in ``lines`` (the first ``stop_after`` of them)."""
    return list(itertools.islice(iter_sse(lines), stop_after))


def children(pid: int) -> list[int]:
    """PIDs of the children of process ``pid`` (started by any of its threads)."""
    out = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            out += [int(p) for p in (task / "children").read_text().split()]
        except FileNotFoundError:  # the thread ended
            continue
    return out


def wait_for(predicate, *, timeout: float, interval: float = 0.2, what: str = "condition"):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(interval)
    raise TimeoutError(f"timed out after {timeout:.0f} s waiting for {what}")


def wait_serve_up(process: subprocess.Popen, base: str, log: Path, *,
                  timeout: float = 120) -> None:
    """Wait until ``photocollage serve`` answers ``/health`` at ``base``; fail with the end
    of its ``log`` if it exits first."""
    import httpx

    def up() -> bool:
        if process.poll() is not None:
            raise RuntimeError(f"serve exited: {log.read_text()[-3000:]}")
        try:
            return httpx.get(f"{base}/health", timeout=5).status_code == 200
        except httpx.TransportError:
            return False

    wait_for(up, timeout=timeout, what="photocollage serve")
