"""Creating a collage job (services.collages): its parameters checked once, and stored."""

from __future__ import annotations

import pytest
from sqlalchemy.orm import Session

from backend.db.models import Collage, CollageState, JobEvent, Library, Photo, PhotoState, Target
from backend.services import collages
from backend.services.errors import Conflict, InvalidInput
from backend.settings import Settings
from tests.unit.backend.services.people import person
from worker.engine.params import Params, make_params


def _library(session: Session, owner: str, photos: int) -> tuple[Library, Target]:
    library = Library(name="L", owner_id=owner)
    session.add(library)
    session.flush()
    for i in range(photos):
        session.add(Photo(library_id=library.id, sha256=f"{i:064x}", original_key=f"k{i}",
                          original_name=f"{i}.jpg", size_bytes=1, state=PhotoState.INDEXED))
    target = Target(sha256="t" * 64, key="t", name="t.png", owner_id=owner, width=64,
                    height=48)
    session.add(target)
    session.flush()
    return library, target


def test_validate_params_makes_the_params_and_names_a_bad_one() -> None:
    params = collages.validate_params({"s_roi": 2.5}, "accurate")
    assert isinstance(params, Params)
    assert params == make_params({"s_roi": 2.5}, preset="accurate")
    with pytest.raises(InvalidInput) as bad:
        collages.validate_params({"s_roi": 9}, "balanced")
    assert (bad.value.code, bad.value.details) == ("invalid_parameter", {"parameter": "s_roi"})
    with pytest.raises(InvalidInput) as preset:
        collages.validate_params({}, "fast")
    assert (preset.value.code, preset.value.details) == ("invalid_preset",
                                                         {"parameter": "preset"})


def test_a_job_stores_the_params_it_validated_queued_with_its_event(session: Session,
                                                                    settings: Settings) -> None:
    me = person(session, "u")
    library, target = _library(session, "u", photos=3)
    request = collages.JobRequest(library_id=library.id, params={"s_roi": 2.5, "levels": 2},
                                  preset="discernible", seed=11, target_id=target.id)
    job = collages.create_collage(session, me, settings, request, target)
    stored = session.get(Collage, job.id)
    assert stored.state == CollageState.QUEUED and stored.seed == 11
    # the whole validated set, the preset's values under the request's: what the worker reads
    assert stored.params == make_params({"s_roi": 2.5, "levels": 2},
                                        preset="discernible").to_dict()
    assert Params(**stored.params).s_roi == 2.5 and stored.levels == 2
    session.flush()  # the sessions do not flush by themselves
    assert [e.type for e in session.query(JobEvent).filter_by(collage_id=job.id)] == ["state"]


def test_a_library_too_small_or_a_bad_seed_is_refused_before_a_job_exists(
        session: Session, settings: Settings) -> None:
    me = person(session, "u")
    library, target = _library(session, "u", photos=1)
    request = collages.JobRequest(library_id=library.id, params={}, target_id=target.id)
    with pytest.raises(Conflict) as small:
        collages.create_collage(session, me, settings, request, target)
    assert small.value.code == "library_too_small" and "at least 2" in str(small.value)
    bigger, _ = _library(session, "u", photos=2)
    seeded = collages.JobRequest(library_id=bigger.id, params={}, seed=-1, target_id=target.id)
    with pytest.raises(InvalidInput, match="seed"):
        collages.create_collage(session, me, settings, seeded, target)
    assert session.query(Collage).count() == 0
