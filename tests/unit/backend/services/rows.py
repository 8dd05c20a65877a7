"""Teams, libraries, photos and collage jobs as rows, and encoded images, for the
service tests."""

from __future__ import annotations

import io
from datetime import datetime
from typing import Any

from PIL import Image
from sqlalchemy.orm import Session

from backend.db.models import Collage, Library, Photo, PhotoState, Team
from tests.conftest import synthetic_photo

#: A storage key of the form storage gives (content-addressed), for a job's target.
TARGET_KEY = "ab/" + "c" * 62 + ".png"


def teams(session: Session, *ids: str, **values: Any) -> list[Team]:
    """Teams ``ids`` (named as their id), each with ``values`` (quotas)."""
    rows = [Team(id=ident, name=ident, **values) for ident in ids]
    session.add_all(rows)
    session.flush()
    return rows


def library(session: Session, *, team: str | None = None, owner: str | None = None,
            name: str = "L") -> Library:
    row = Library(name=name, team_id=team, owner_id=owner)
    session.add(row)
    session.flush()
    return row


def photo(session: Session, lib: Library, n: int, *, size: int = 1, key: str | None = None,
          state: PhotoState = PhotoState.INDEXED, **values: Any) -> Photo:
    """Photo ``n`` of ``lib`` (its sha256 made from ``n``; its key ``key`` or one of its own)."""
    row = Photo(library_id=lib.id, sha256=f"{n:064x}", original_key=key or f"k{n}",
                original_name=f"{n}.jpg", size_bytes=size, state=state, **values)
    session.add(row)
    session.flush()
    return row


def job(session: Session, lib: Library, *, created_at: datetime | None = None,
        **values: Any) -> Collage:
    """A collage job of ``lib`` (queued unless ``state`` says otherwise)."""
    row = Collage(library_id=lib.id, params={}, target_key=values.pop("target_key", TARGET_KEY),
                  **({"created_at": created_at} if created_at else {}), **values)
    session.add(row)
    session.flush()
    return row


def encoded(seed: int = 0, *, size: tuple[int, int] = (48, 64), format: str = "PNG") -> bytes:
    """A distinct synthetic photo of ``size`` (height, width) per seed, encoded."""
    out = io.BytesIO()
    Image.fromarray(synthetic_photo(*size, seed=seed)).save(out, format=format)
    return out.getvalue()
