"""Model round-trips shared by the SQLite unit tests and the PostgreSQL integration test."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta, timezone

import pytest
import sqlalchemy as sa
from sqlalchemy.orm import Session

from backend.db.models import (
    Collage,
    CollagePass,
    CollageState,
    JobEvent,
    Library,
    Photo,
    PhotoState,
)

SHA_A = "a" * 64
SHA_B = "b" * 64


def make_library(session: Session, name: str = "Holidays") -> Library:
    library = Library(name=name)
    session.add(library)
    session.flush()
    return library


def make_photo(library: Library, sha256: str = SHA_A, **fields: object) -> Photo:
    values: dict[str, object] = {
        "sha256": sha256,
        "original_key": f"{sha256[:2]}/{sha256[2:]}.jpg",
        "original_name": "beach.jpg",
        "size_bytes": 12_345,
    }
    return Photo(library=library, **(values | fields))


def make_collage(library: Library, **fields: object) -> Collage:
    values: dict[str, object] = {"params": {"tile_count": 12}, "target_key": "cd/" + "e" * 62}
    return Collage(library=library, **(values | fields))


def check_full_round_trip(session: Session) -> None:
    """Write one of everything, read it back in a fresh session, check every column."""
    library = make_library(session)
    photo = make_photo(library, width=640, height=480)
    rejected = make_photo(library, SHA_B, state=PhotoState.REJECTED, reason="not an image")
    started = datetime(2026, 3, 1, 12, 0, tzinfo=timezone(timedelta(hours=2)))
    params = {"tile_count": 40, "levels": [1, 2, 3], "color": {"transfer": True, "gain": 0.5},
              "name": "üñí©ødé"}
    collage = make_collage(library, params=params, seed=2**40, state=CollageState.RUNNING,
                           started_at=started, progress=0.25, stage="matching")
    collage.passes = [
        CollagePass(level=level, image_key=f"im{level}", error_map_key=f"err{level}",
                    metrics={"rmse": 0.1 / level, "tiles": level * 4})
        for level in (2, 1)
    ]
    session.add_all([photo, rejected, collage])
    session.flush()
    events = [JobEvent(collage_id=collage.id, type=kind, payload={"n": n})
              for n, kind in enumerate(["stage", "progress", "pass"])]
    session.add_all(events)
    session.commit()
    ids = (library.id, photo.id, collage.id)
    session.expunge_all()

    library, photo, collage = (
        session.get(Library, ids[0]), session.get(Photo, ids[1]), session.get(Collage, ids[2])
    )
    assert library is not None and photo is not None and collage is not None
    assert len(library.id) == 36
    assert library.photo_count == 0
    assert library.created_at.tzinfo is UTC
    assert abs(library.created_at - datetime.now(UTC)) < timedelta(minutes=5)
    assert library.updated_at >= library.created_at
    assert {p.sha256 for p in library.photos} == {SHA_A, SHA_B}
    assert photo.state is PhotoState.PENDING and photo.state == "pending"
    assert (photo.width, photo.height, photo.size_bytes) == (640, 480, 12_345)
    assert session.get(Photo, rejected.id).reason == "not an image"

    assert collage.state is CollageState.RUNNING
    assert collage.params == params
    assert collage.seed == 2**40
    assert collage.started_at == started and collage.started_at.tzinfo is UTC
    assert collage.started_at.hour == 10
    assert collage.finished_at is None and collage.result_key is None
    assert (collage.progress, collage.stage) == (0.25, "matching")
    assert [p.level for p in collage.passes] == [1, 2]
    assert collage.passes[1].metrics == {"rmse": 0.05, "tiles": 8}
    assert collage.passes[0].active_key is None

    stored = session.scalars(
        sa.select(JobEvent).where(JobEvent.collage_id == collage.id, JobEvent.id > 0)
        .order_by(JobEvent.id)
    ).all()
    assert [e.type for e in stored] == ["stage", "progress", "pass"]
    assert [e.payload for e in stored] == [{"n": 0}, {"n": 1}, {"n": 2}]
    assert stored[0].id < stored[1].id < stored[2].id

    # A JSON column in a query: the stored document is real JSON.
    found = session.scalars(
        sa.select(Collage.id).where(Collage.params["tile_count"].as_integer() == 40)
    ).all()
    assert found == [collage.id]

    old = library.updated_at
    library.name = "Renamed"
    session.commit()
    assert library.updated_at > old


def check_constraints(session: Session) -> None:
    library = make_library(session)
    other = make_library(session, "Other")
    session.add(make_photo(library))
    session.add(make_photo(other))  # the same bytes in another library are fine
    session.commit()

    session.add(make_photo(library, original_name="again.jpg"))
    with pytest.raises(sa.exc.IntegrityError):
        session.commit()
    session.rollback()

    session.add(Photo(library_id="no-such-library", sha256=SHA_B, original_key="k",
                      original_name="x.jpg", size_bytes=1))
    with pytest.raises(sa.exc.IntegrityError):
        session.commit()
    session.rollback()

    collage = make_collage(library)
    session.add(collage)
    session.commit()
    session.add_all([CollagePass(collage_id=collage.id, level=1, image_key="a",
                                 error_map_key="b") for _ in range(2)])
    with pytest.raises(sa.exc.IntegrityError):
        session.commit()
    session.rollback()

    # The CHECK constraint holds even against raw SQL.
    with pytest.raises(sa.exc.IntegrityError):
        session.execute(sa.update(Photo).where(Photo.library_id == library.id)
                        .values(state=sa.literal_column("'exploded'")))
    session.rollback()

    with pytest.raises(sa.exc.StatementError, match="naive datetime"):
        session.add(make_collage(library, started_at=datetime(2026, 1, 1)))
        session.commit()
    session.rollback()


def check_cascading_delete(session: Session) -> None:
    library = make_library(session)
    collage = make_collage(library)
    session.add_all([make_photo(library), collage])
    session.flush()
    collage.passes.append(CollagePass(level=1, image_key="a", error_map_key="b"))
    session.add(JobEvent(collage_id=collage.id, type="stage", payload={}))
    session.commit()
    # Delete through SQL, as the database itself must cascade (ON DELETE CASCADE).
    session.execute(sa.delete(Library).where(Library.id == library.id))
    session.commit()
    for model in (Photo, Collage, CollagePass, JobEvent):
        assert session.scalar(sa.select(sa.func.count()).select_from(model)) == 0
