"""One matching pass spread over every worker (issue "one job across many workers").

The job's worker writes the pass's pieces ("chunks") into a work folder on the
shared data directory and sends one ``match_chunk`` task per chunk; any worker
that takes one *claims* it (an ``O_EXCL`` file), matches it and writes the
result atomically. The job's worker claims and computes chunks itself while it
waits, from the far end, so a pass always completes even when no other worker
is free (no deadlock with every process busy) and gets faster with each worker
that helps. A claim whose result does not appear within ``CLAIM_TIMEOUT`` is
computed again (its worker died); matching is deterministic, so either result
is the same.
"""

from __future__ import annotations

import logging
import math
import os
import pickle
import shutil
import socket
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

from backend.queue import MATCH_CHUNK, TaskQueue
from worker.engine.matching import Candidate, MatchTarget, TileJob
from worker.engine.parallel import match_in_worker
from worker.engine.params import Params

log = logging.getLogger(__name__)

#: Seconds a claimed chunk may take before the job's worker computes it itself.
CLAIM_TIMEOUT = 120.0
POLL_SECONDS = 0.02
_TARGET = "target.pkl"


class PassAbandoned(Exception):
    """The runner stopped waiting because the job is being cancelled (or was lost)."""


def _atomic_pickle(path: Path, value: Any) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "wb") as handle:
        pickle.dump(value, handle, protocol=pickle.HIGHEST_PROTOCOL)
    os.replace(tmp, path)


def _claim(path: Path) -> bool:
    try:
        fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
    except FileExistsError:
        return False
    with os.fdopen(fd, "w") as handle:
        handle.write(f"{socket.gethostname()}:{os.getpid()}")
    return True


def worker_name() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


_TARGETS: dict[Path, Any] = {}


def _job_target(workdir: Path) -> Any:
    """The job's matching target, read once per process and job (not once per chunk)."""
    target = _TARGETS.get(workdir)
    if target is None:
        with open(workdir / _TARGET, "rb") as handle:
            target = pickle.load(handle)
        _TARGETS.clear()  # one job at a time per process
        _TARGETS[workdir] = target
    return target


def compute_chunk(pass_dir: Path, index: int) -> str | None:
    """Claim chunk ``index`` of the pass in ``pass_dir`` and match it; returns who
    computed it, or None if it was claimed already or the pass is gone."""
    chunk = pass_dir / f"chunk{index}.pkl"
    if not chunk.exists() or not _claim(pass_dir / f"chunk{index}.claim"):
        return None
    try:
        with open(pass_dir / "pass.pkl", "rb") as handle:
            library_path, params = pickle.load(handle)
        target = _job_target(pass_dir.parent)
        with open(chunk, "rb") as handle:
            jobs = pickle.load(handle)
    except FileNotFoundError:  # the job finished or was cancelled meanwhile
        return None
    result = match_in_worker(library_path, jobs, target, params)
    who = worker_name()
    if pass_dir.exists():
        _atomic_pickle(pass_dir / f"chunk{index}.result", (who, result))
    return who


class SharedRunner:
    """A :class:`~worker.engine.parallel.MatchRunner` that fans each pass out as
    ``match_chunk`` tasks.

    ``workdir`` is the job's folder under the shared data directory; ``cancelled``
    is polled while waiting. ``computed_by`` counts chunks per worker.
    """

    def __init__(self, workdir: Path, library_path: str, queue: TaskQueue | None, *,
                 chunks: int, cancelled: Callable[[], bool] = lambda: False) -> None:
        self.workdir = Path(workdir)
        self.library_path = library_path
        self.queue = queue
        self.chunks = chunks
        self.cancelled = cancelled
        self.passes = 0
        self.computed_by: dict[str, int] = {}
        self.workdir.mkdir(parents=True, exist_ok=True)
        # the pipeline tiles the next level here while it composites this one
        # (OpenCV and NumPy release the GIL for most of that work)
        self.executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix="tiling")

    def close(self) -> None:
        self.executor.shutdown(wait=True, cancel_futures=True)
        shutil.rmtree(self.workdir, ignore_errors=True)

    def __call__(self, jobs: Sequence[TileJob], target: MatchTarget,
                 params: Params) -> Iterator[list[list[Candidate]]]:
        if not jobs:
            return
        if not (self.workdir / _TARGET).exists():
            _atomic_pickle(self.workdir / _TARGET, target)
        pass_dir = self.workdir / f"pass{self.passes}"
        self.passes += 1
        pass_dir.mkdir()
        _atomic_pickle(pass_dir / "pass.pkl", (self.library_path, params))
        size = max(1, math.ceil(len(jobs) / self.chunks))
        parts = [jobs[i:i + size] for i in range(0, len(jobs), size)]
        for i, part in enumerate(parts):
            _atomic_pickle(pass_dir / f"chunk{i}.pkl", list(part))
        if self.queue is not None:
            self._offer(pass_dir, len(parts))
        yield from self._collect(pass_dir, len(parts))

    def _offer(self, pass_dir: Path, n: int) -> None:
        """Send one ``match_chunk`` task per chunk; with the broker down (a Redis
        restart) this process computes the chunks nobody else claims."""
        for i in range(n):
            try:
                self.queue.send(MATCH_CHUNK, [str(pass_dir), i])
            except Exception as exc:  # kombu's OperationalError and the like
                log.warning("the broker refused match chunks (%s); computing them here", exc)
                return

    def _collect(self, pass_dir: Path, n: int) -> Iterator[list]:
        claimed_at: dict[int, float] = {}
        for i in range(n):
            while True:
                result = self._result(pass_dir, i)
                if result is not None:
                    yield result
                    break
                if self.cancelled():
                    raise PassAbandoned(str(pass_dir))
                if self._help(pass_dir, i, n):
                    continue
                started = claimed_at.setdefault(i, time.monotonic())
                if time.monotonic() - started > CLAIM_TIMEOUT:
                    # the claimer died: compute it here (same result)
                    (pass_dir / f"chunk{i}.claim").unlink(missing_ok=True)
                    continue
                time.sleep(POLL_SECONDS)

    def _result(self, pass_dir: Path, i: int) -> list | None:
        path = pass_dir / f"chunk{i}.result"
        try:
            with open(path, "rb") as handle:
                who, result = pickle.load(handle)
        except FileNotFoundError:
            return None
        self.computed_by[who] = self.computed_by.get(who, 0) + 1
        return result

    def _help(self, pass_dir: Path, waiting_for: int, n: int) -> bool:
        """Compute the unclaimed chunk furthest from the one awaited; False if none."""
        for j in range(n - 1, waiting_for - 1, -1):
            if not (pass_dir / f"chunk{j}.claim").exists() and compute_chunk(pass_dir, j):
                return True
        return False
