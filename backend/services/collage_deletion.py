"""Deleting a collage: its row, passes, print renders and events, then the files only it used.

Who may cancel a collage may delete it (its creator, the owners and editors of the team
it was made in, administrators; not viewers, not read-only tokens). A queued collage is
cancelled and deleted at once; a running one is refused (409 ``collage_running``): cancel
it first, it stops at its next progress point, then delete it. Its print renders go with
it, also one being rendered (the worker finds its row gone and stops). Stored objects are
content-addressed and may be shared (a rerun with the same seed, the target's file), so a
file is removed only once no row refers to it. The storage quota counts library photos,
which a collage does not hold: deleting one frees disk space and a job slot if it was
queued, not photo quota.
"""

from __future__ import annotations

import sqlalchemy as sa
from sqlalchemy.orm import Session

from backend.db.models import Collage, CollagePass, CollageState, PrintJob
from backend.services import access, audit
from backend.services.access import Action, Principal
from backend.services.errors import Conflict
from backend.services.uploads import discard_unreferenced
from backend.storage import Storage


def files_of(session: Session, job: Collage) -> set[str]:
    """Every storage key the collage's rows hold."""
    keys = {job.target_key, job.result_key, job.plan_key, job.layers_key, job.animation_key}
    for row in session.execute(sa.select(CollagePass.image_key, CollagePass.error_map_key,
                                         CollagePass.active_key)
                               .where(CollagePass.collage_id == job.id)):
        keys.update(row)
    keys.update(session.scalars(sa.select(PrintJob.result_key)
                                .where(PrintJob.collage_id == job.id)))
    return {key for key in keys if key}


def delete_collage(session: Session, principal: Principal, storage: Storage,
                   collage_id: str) -> None:
    """Delete the collage (queued or finished; a running one: :class:`Conflict`)."""
    job = access.collage(session, principal, collage_id, Action.DELETE)
    if job.state == CollageState.RUNNING:
        raise Conflict("the collage is running: cancel it first, then delete it once it "
                       "has stopped", code="collage_running", details={"state": "running"})
    keys = files_of(session, job)
    audit.record(session, job.team_id, principal.user_id, "collage.deleted", "collage",
                 job.id, {"library_id": job.library_id, "state": job.state.value})
    session.delete(job)
    session.flush()
    discard_unreferenced(session, storage, keys)
