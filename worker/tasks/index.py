from __future__ import annotations

from backend.queue import INDEX_LIBRARY
from worker.context import context
from worker.engine.store import StoreLockedError
from worker.indexing import index_library as _index_library
from worker.tasks.base import task


@task(INDEX_LIBRARY)
def index_library(self, library_id: str) -> dict[str, int]:
    """Index a library's new photos (another worker indexing it: retry shortly)."""
    try:
        return _index_library(context(), library_id)
    except StoreLockedError as exc:
        raise self.retry(countdown=2) from exc
