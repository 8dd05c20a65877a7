"""Data safety: ``photocollage check`` (orphaned objects, missing or damaged originals,
missing indexes) and ``photocollage reindex`` (rebuild every index from the originals)."""

from __future__ import annotations

import hashlib
import shutil
from dataclasses import dataclass, field
from pathlib import Path

from backend.services import consistency, indexing
from backend.storage.base import KEY, digest_of
from worker.context import WorkerContext
from worker.indexing import index_library


@dataclass
class CheckReport:
    objects: int = 0
    orphaned: list[str] = field(default_factory=list)
    missing_originals: list[tuple[str, str, str]] = field(default_factory=list)  # photo, name, key
    missing_objects: list[str] = field(default_factory=list)
    damaged: list[str] = field(default_factory=list)
    missing_indexes: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not (self.orphaned or self.missing_originals or self.missing_objects
                    or self.damaged or self.missing_indexes)


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        while chunk := handle.read(1024 * 1024):
            digest.update(chunk)
    return digest.hexdigest()


def check(context: WorkerContext, *, verify: bool = True) -> CheckReport:
    """Compare storage with the database; with ``verify``, re-hash every object."""
    report = CheckReport()
    root = context.storage.root
    stored = {str(p.relative_to(root)) for p in root.glob("*/*") if p.is_file()
              and KEY.fullmatch(str(p.relative_to(root)))} if root.exists() else set()
    report.objects = len(stored)
    with context.sessions() as session:
        referenced = consistency.referenced_keys(session)
        originals = consistency.originals(session)
        indexed = consistency.indexed_libraries(session)
    report.missing_originals = [(pid, name, key) for pid, name, key in originals
                                if key not in stored]
    photo_keys = {k for _p, _n, k in report.missing_originals}
    report.missing_objects = sorted(k for k in referenced - stored if k not in photo_keys)
    report.missing_indexes = [library_id for library_id in indexed if not (
        context.settings.stores_dir / library_id / "manifest.json").exists()]
    report.orphaned = sorted(stored - referenced)
    if verify:
        report.damaged = sorted(k for k in stored if _sha256(root / k) != digest_of(k))
    return report


def delete_orphans(context: WorkerContext, report: CheckReport) -> int:
    for key in report.orphaned:
        context.storage.delete(key)
    return len(report.orphaned)


def reindex(context: WorkerContext, library_ids: list[str] | None = None) -> dict[str, dict]:
    """Rebuild the index of each library from its originals (all libraries by default).

    The old index is moved aside and removed only when the new one is complete; photos
    are pending meanwhile and get their state again from the new index.
    """
    out = {}
    with context.sessions() as session:
        ids = library_ids or indexing.library_ids(session)
    for library_id in ids:
        store = context.settings.stores_dir / library_id
        aside = store.with_name(f"{library_id}.old")
        shutil.rmtree(aside, ignore_errors=True)
        if store.exists():
            store.rename(aside)
        with context.sessions() as session:
            indexing.mark_pending(session, library_id)
            session.commit()
        try:
            out[library_id] = index_library(context, library_id)
        except BaseException:
            if aside.exists() and not store.exists():
                aside.rename(store)
            raise
        shutil.rmtree(aside, ignore_errors=True)
    return out
