from __future__ import annotations

import pytest
import sqlalchemy as sa
from sqlalchemy.orm import Session

from backend.db.models import CollageState, JobEvent
from tests.unit.backend.db.roundtrip import (
    check_cascading_delete,
    check_constraints,
    check_full_round_trip,
    make_collage,
    make_library,
)


def test_models_round_trip(session: Session) -> None:
    check_full_round_trip(session)


def test_constraints_are_enforced(session: Session) -> None:
    check_constraints(session)


def test_deleting_a_library_cascades_in_the_database(session: Session) -> None:
    check_cascading_delete(session)


def test_event_ids_are_never_reused(session: Session) -> None:
    collage = make_collage(make_library(session))
    session.add(collage)
    session.flush()
    first = JobEvent(collage_id=collage.id, type="stage", payload={})
    session.add(first)
    session.commit()
    last_id = first.id
    session.delete(first)
    session.commit()
    second = JobEvent(collage_id=collage.id, type="stage", payload={})
    session.add(second)
    session.commit()
    assert second.id > last_id


def test_finished_states() -> None:
    assert {s for s in CollageState if s.finished} == {"succeeded", "failed", "cancelled"}


def test_invalid_state_is_refused_before_the_database(session: Session) -> None:
    library = make_library(session)
    session.add(make_collage(library, state="exploded"))
    with pytest.raises(sa.exc.StatementError, match="'exploded' is not among"):
        session.commit()
