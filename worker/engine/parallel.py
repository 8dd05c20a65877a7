"""Process pools for the engine's parallel stages (indexing, matching)."""

from __future__ import annotations

import multiprocessing
import signal
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor

import cv2

__all__ = ["process_pool"]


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
