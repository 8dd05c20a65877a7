"""What ``photocollage check`` compares storage with (services.consistency)."""

from __future__ import annotations

import sqlalchemy as sa
from sqlalchemy.orm import Session

from backend.db.models import KEY_COLUMNS, CollagePass, PhotoState, PrintJob, Target
from backend.services import consistency
from tests.unit.backend.services import rows
from tests.unit.backend.services.people import person


def test_every_key_column_is_referenced_and_nothing_else(session: Session) -> None:
    person(session, "u")
    lib = rows.library(session, owner="u")
    rows.photo(session, lib, 1, key="original", thumbnail_key="thumbnail")
    rows.photo(session, lib, 2, key="original")  # the same object twice: one key
    session.add(Target(sha256="0" * 64, key="target", name="t", owner_id="u", width=1,
                       height=1))
    job = rows.job(session, lib, target_key="collage-target", result_key="result",
                   plan_key="plan", layers_key="layers", animation_key="animation")
    session.add_all([CollagePass(collage_id=job.id, level=0, image_key="pass",
                                 error_map_key="error-map", active_key="active"),
                     CollagePass(collage_id=job.id, level=1, image_key="pass-1",
                                 error_map_key="error-map-1"),  # no active tiles: NULL
                     PrintJob(collage_id=job.id, size=4000, result_key="print"),
                     PrintJob(collage_id=job.id, size=8000)])  # not rendered yet
    session.flush()
    assert consistency.referenced_keys(session) == {
        "original", "thumbnail", "target", "collage-target", "result", "plan", "layers",
        "animation", "pass", "error-map", "active", "pass-1", "error-map-1", "print"}
    # every key column has a row above (a new column: add one)
    assert all(session.scalar(sa.select(column).where(column.is_not(None)).limit(1))
               for column in KEY_COLUMNS)


def test_originals_and_the_libraries_that_should_have_an_index(session: Session) -> None:
    indexed, waiting = rows.library(session), rows.library(session)
    one = rows.photo(session, indexed, 1, key="k1")
    rows.photo(session, indexed, 2, state=PhotoState.REJECTED)
    pending = rows.photo(session, waiting, 3, key="k3", state=PhotoState.PENDING)
    assert set(consistency.originals(session)) >= {(one.id, "1.jpg", "k1"),
                                                   (pending.id, "3.jpg", "k3")}
    assert len(consistency.originals(session)) == 3
    assert consistency.indexed_libraries(session) == [indexed.id]
