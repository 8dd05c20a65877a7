"""Indexing a library: bring its engine store in step with its photo rows.

The store (``stores/<library id>``) is keyed by photo id; sources are the
originals in storage. Rejected photos get their reason at once; indexed ones
get their size and a thumbnail as each batch is committed, so a library's
grid fills in while indexing runs. Photos uploaded meanwhile are picked up by
another round before the task ends.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from backend.db.models import PhotoState
from backend.services import indexing
from backend.storage import CorruptObject
from worker.context import WorkerContext
from worker.engine.index import FileRejected, IndexFinished, IndexProgress, update_index
from worker.engine.store import Library, StoreError

#: Update photo states every this many processed files.
SYNC_EVERY = 48


def _sync(context: WorkerContext, library_id: str, store: Path,
          rejected: Mapping[str, str]) -> None:
    try:
        index = Library.open(store)
    except StoreError:
        index = None
    by_sha = {sha: i for i, sha in enumerate(index.sha256)} if index is not None else {}

    def indexed(sha: str) -> indexing.Indexed | None:
        if (i := by_sha.get(sha)) is None:
            return None
        height, width = (int(v) for v in index.sizes[i])
        return indexing.Indexed(height, width, index.thumbnail_path(i))

    with context.sessions() as session:
        indexing.record(session, context.storage, library_id, rejected, indexed)
        session.commit()


def index_library(context: WorkerContext, library_id: str) -> dict[str, int]:
    """Index every photo of the library not yet in its store; forget removed ones.

    Raises ``StoreLockedError`` when another worker is indexing the same library.
    """
    store = context.settings.stores_dir / library_id
    totals = {"rounds": 0, "indexed": 0, "rejected": 0}
    done: set[str] = set()
    while True:
        with context.sessions() as session:
            rows = indexing.photos_of(session, library_id)
        if rows is None:  # the library is gone
            return totals
        sources, missing = {}, {}
        for pid, key, state in rows:
            try:  # a photo still to index is read whole anyway: check its hash first
                sources[pid] = (context.storage.verified_path(key)
                                if state == PhotoState.PENDING else context.storage.path(key))
            except FileNotFoundError:
                missing[pid] = ("the original file is missing from storage; upload it again "
                                "(`photocollage check` lists such photos)")
            except CorruptObject as exc:
                missing[pid] = str(exc)
        pending = {pid for pid, _key, state in rows if state == PhotoState.PENDING}
        if totals["rounds"] and not (pending - done):
            return totals
        totals["rounds"] += 1
        rejected: dict[str, str] = dict(missing)
        for event in update_index(sources, store, max_pixels=context.settings.max_pixels,
                                  workers=1, batch_size=SYNC_EVERY):
            if isinstance(event, FileRejected):
                rejected[event.name] = event.reason
            elif isinstance(event, IndexProgress) and event.done % SYNC_EVERY == 0:
                _sync(context, library_id, store, rejected)
            elif isinstance(event, IndexFinished):
                totals["indexed"] += event.summary.described
        totals["rejected"] += len(rejected)
        _sync(context, library_id, store, rejected)
        done |= pending
