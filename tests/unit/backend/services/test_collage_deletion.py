"""Deleting a collage (services.collage_deletion): by whoever may cancel it, not while
it runs; its rows go, and the files only it used."""

from __future__ import annotations

import pytest
import sqlalchemy as sa
from sqlalchemy.orm import Session

from backend.db.models import (
    AuditEntry,
    Collage,
    CollagePass,
    CollageState,
    JobEvent,
    PrintJob,
    Role,
    Target,
)
from backend.services import collage_deletion
from backend.services.errors import Conflict, Forbidden
from backend.storage import LocalStorage
from tests.unit.backend.services import rows
from tests.unit.backend.services.people import person


def count(session: Session, model) -> int:
    return session.scalar(sa.select(sa.func.count()).select_from(model)) or 0


def test_a_finished_collage_goes_with_its_rows_and_the_files_only_it_used(
        session: Session, storage: LocalStorage) -> None:
    creator = person(session, "c", a=Role.VIEWER)
    put = {name: storage.put_bytes(name.encode(), suffix=".png")
           for name in ("target", "result", "shared", "pass", "error", "print", "plan")}
    session.add(Target(sha256="0" * 64, key=put["target"], name="t", owner_id="c", width=1,
                       height=1))
    lib = rows.library(session, team="a")
    job = rows.job(session, lib, state=CollageState.SUCCEEDED, created_by="c", team_id="a",
                   target_key=put["target"], result_key=put["result"], plan_key=put["plan"],
                   animation_key=put["shared"])
    rerun = rows.job(session, lib, state=CollageState.SUCCEEDED, result_key=put["shared"])
    session.add_all([CollagePass(collage_id=job.id, level=0, image_key=put["pass"],
                                 error_map_key=put["error"]),
                     PrintJob(collage_id=job.id, size=4000, result_key=put["print"]),
                     JobEvent(collage_id=job.id, type="state", payload={})])
    session.flush()
    assert collage_deletion.files_of(session, job) == set(put.values())
    collage_deletion.delete_collage(session, creator, storage, job.id)
    assert session.get(Collage, job.id) is None and session.get(Collage, rerun.id)
    assert [count(session, m) for m in (CollagePass, PrintJob, JobEvent)] == [0, 0, 0]
    kept = {name for name, key in put.items() if storage.exists(key)}
    assert kept == {"target", "shared"}  # the target row and the rerun still use them
    entry = session.scalars(sa.select(AuditEntry)).one()
    assert (entry.team_id, entry.action, entry.details) == (
        "a", "collage.deleted", {"library_id": lib.id, "state": "succeeded"})


def test_a_running_collage_is_refused_a_queued_one_goes(session: Session,
                                                       storage: LocalStorage) -> None:
    me = person(session, "u")
    lib = rows.library(session, owner="u")
    running = rows.job(session, lib, state=CollageState.RUNNING, created_by="u")
    queued = rows.job(session, lib, created_by="u")
    with pytest.raises(Conflict) as busy:
        collage_deletion.delete_collage(session, me, storage, running.id)
    assert (busy.value.code, busy.value.details) == ("collage_running", {"state": "running"})
    collage_deletion.delete_collage(session, me, storage, queued.id)
    assert [j.id for j in session.scalars(sa.select(Collage))] == [running.id]


def test_the_teams_editors_delete_its_viewers_do_not(session: Session,
                                                    storage: LocalStorage) -> None:
    person(session, "c", a=Role.VIEWER)
    editor = person(session, "e", a=Role.EDITOR)
    viewer = person(session, "v", a=Role.VIEWER)
    lib = rows.library(session, team="a")
    job = rows.job(session, lib, state=CollageState.FAILED, created_by="c", team_id="a")
    with pytest.raises(Forbidden):
        collage_deletion.delete_collage(session, viewer, storage, job.id)
    collage_deletion.delete_collage(session, editor, storage, job.id)
    assert count(session, Collage) == 0
