"""The engine's runners: process pools and where a pass's matching runs.

A :class:`MatchRunner` runs :func:`~worker.engine.matching.match_tiles` over the tile
jobs of one pass (thesis 4.4) and yields their candidates chunk by chunk, in order;
the pipeline depends on this protocol only. :func:`local_runner` matches in this
process, :func:`executor_runner` over a process pool, and the service's
``worker.fanout.SharedRunner`` over every worker; the pool's processes (and the
service's ``match_chunk`` tasks) call :func:`match_in_worker`.
"""

from __future__ import annotations

import math
import multiprocessing
import signal
from collections.abc import Iterator, Sequence
from concurrent.futures import Executor, ProcessPoolExecutor
from typing import Protocol

import cv2

from .library import PhotoLibrary
from .matching import Candidate, FeatureCache, MatchTarget, TileJob, channel_weights, match_tiles
from .params import Params

__all__ = [
    "MatchRunner",
    "executor_runner",
    "local_runner",
    "match_in_worker",
    "process_pool",
]


class MatchRunner(Protocol):
    """Runs the matching of a pass: one list of candidates per tile job, in chunks.

    ``executor`` is where the pipeline may run the next level's tiling while it
    composites this one (None: it tiles in its own thread, after compositing).
    """

    @property
    def executor(self) -> Executor | None: ...

    def __call__(self, jobs: Sequence[TileJob], target: MatchTarget,
                 params: Params) -> Iterator[list[list[Candidate]]]: ...


def _init_worker() -> None:
    # The parent handles Ctrl-C and shuts the pool down; one OpenCV thread per process.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    cv2.setNumThreads(1)


def process_pool(workers: int, *, preload: Sequence[str] = ()) -> ProcessPoolExecutor:
    """A pool of ``workers`` processes forked from a ``forkserver``.

    The server is a clean single-threaded process (no inherited locks or
    OpenCV/BLAS thread pools) that imported ``preload`` once, so starting
    workers is cheap; ``spawn`` is used where there is no forkserver.
    """
    methods = multiprocessing.get_all_start_methods()
    method = "forkserver" if "forkserver" in methods else "spawn"
    context = multiprocessing.get_context(method)
    if method == "forkserver" and preload:
        context.set_forkserver_preload(list(preload))
    return ProcessPoolExecutor(workers, mp_context=context, initializer=_init_worker)


class _LocalRunner:
    """Matching in this process, one tile job a chunk (see :func:`local_runner`)."""

    executor: Executor | None = None

    def __init__(self, library: PhotoLibrary) -> None:
        self.library = library
        self._caches: dict[bytes, FeatureCache] = {}

    def __call__(self, jobs: Sequence[TileJob], target: MatchTarget,
                 params: Params) -> Iterator[list[list[Candidate]]]:
        weights = channel_weights(params)
        cache = self._caches.get(weights.tobytes())
        if cache is None:
            self._caches.clear()
            cache = self._caches[weights.tobytes()] = FeatureCache(self.library, weights)
        for job in jobs:
            yield match_tiles([job], target, self.library, params, cache=cache)


def local_runner(library: PhotoLibrary) -> MatchRunner:
    """A runner matching in this process. Its feature cache lives across the passes
    (and the retries) of a collage: the stored keypoints of a photo are read once, and
    photo features at sizes that recur between levels are resized once."""
    return _LocalRunner(library)


class _ExecutorRunner:
    """A pass's tiles in ``chunks`` parts over a process pool (see :func:`executor_runner`)."""

    def __init__(self, executor: Executor, library_path: str, chunks: int) -> None:
        self.executor = executor
        self.library_path = library_path
        self.chunks = chunks

    def __call__(self, jobs: Sequence[TileJob], target: MatchTarget,
                 params: Params) -> Iterator[list[list[Candidate]]]:
        if not jobs:
            return
        size = max(1, math.ceil(len(jobs) / self.chunks))
        parts = [jobs[i:i + size] for i in range(0, len(jobs), size)]
        futures = [self.executor.submit(match_in_worker, self.library_path, part, target, params)
                   for part in parts]
        for future in futures:
            yield future.result()


def executor_runner(executor: Executor, library_path: str, *, chunks: int = 8) -> MatchRunner:
    """A runner that splits a pass's tiles over ``executor``'s processes, which open the
    store at ``library_path`` (:func:`match_in_worker`); the pipeline also runs the next
    level's tiling there while it composites."""
    return _ExecutorRunner(executor, library_path, chunks)


_WORKER_LIBRARIES: dict[str, PhotoLibrary] = {}
_WORKER_CACHES: dict[tuple[str, bytes], FeatureCache] = {}


def match_in_worker(library_path: str, jobs: Sequence[TileJob], target: MatchTarget,
                    params: Params) -> list[list[Candidate]]:
    """Match ``jobs`` against the store at ``library_path`` (a process-pool or task
    entry point): the library is opened once per process and its
    feature cache lives on across tasks (photo sizes recur within a pass)."""
    from .store import Library, manifest_version

    # a store re-indexed since (a long-lived worker) is opened afresh
    version = f"{library_path}@{manifest_version(library_path)}"
    library = _WORKER_LIBRARIES.get(version)
    if library is None:
        cv2.setNumThreads(1)
        _WORKER_LIBRARIES.clear()
        library = _WORKER_LIBRARIES[version] = Library.open(library_path)
    weights = channel_weights(params)
    key = (version, weights.tobytes())
    cache = _WORKER_CACHES.get(key)
    if cache is None:
        _WORKER_CACHES.clear()
        cache = _WORKER_CACHES[key] = FeatureCache(library, weights)
    return match_tiles(jobs, target, library, params, cache=cache)
