"""The concurrent-jobs quota, held under concurrency: check and reservation in one step.

Every job (a collage or a print render) takes a slot of its quota space (a team, or
a person's own libraries) and of the install. Ten requests at once against a quota
of 4 must give exactly 4 jobs, so the count and the insert of the new row happen
while the caller holds a lock that every other creator in the space waits for,
until the caller's transaction ends:

- PostgreSQL: ``SELECT ... FOR UPDATE`` on the space's row (the team, or the
  library's owner) and a transaction-scoped advisory lock for the install-wide cap;
  under READ COMMITTED the count that follows sees every job committed before.
- SQLite: ``BEGIN IMMEDIATE`` takes the database's write lock at once (a
  transaction that has already written holds it since its first write).

Call :func:`reserve` right before adding the job row, then commit promptly.
"""

from __future__ import annotations

import sqlalchemy as sa
from sqlalchemy.orm import Session

from backend.db.models import Collage, CollageState, Library, PrintJob, Team, User
from backend.services import teams
from backend.services.errors import TooManyJobs
from backend.settings import Settings

#: The key of the advisory lock that guards the install-wide cap (any constant).
INSTALL_LOCK = 0x70636A6F62  # "pcjob"
_ACTIVE = (CollageState.QUEUED, CollageState.RUNNING)


def lock(session: Session, library: Library) -> None:
    """Hold the lock of ``library``'s quota space until the transaction ends."""
    connection = session.connection()
    if connection.dialect.name == "sqlite":
        raw = connection.connection.dbapi_connection
        if raw is not None and not raw.in_transaction:
            connection.exec_driver_sql("BEGIN IMMEDIATE")
        return
    if library.team_id is not None:
        session.execute(sa.select(Team.id).where(Team.id == library.team_id).with_for_update())
    elif library.owner_id is not None:
        session.execute(sa.select(User.id).where(User.id == library.owner_id).with_for_update())
    if connection.dialect.name == "postgresql":
        session.execute(sa.select(sa.func.pg_advisory_xact_lock(INSTALL_LOCK)))


def install_active_jobs(session: Session) -> int:
    """Queued and running jobs (collages and prints) of the whole install."""
    collages = session.scalar(sa.select(sa.func.count()).select_from(Collage)
                              .where(Collage.state.in_(_ACTIVE))) or 0
    prints = session.scalar(sa.select(sa.func.count()).select_from(PrintJob)
                            .where(PrintJob.state.in_(_ACTIVE))) or 0
    return collages + prints


def reserve(session: Session, settings: Settings, library: Library) -> None:
    """Lock the quota space and make sure a job slot is free in it and in the install;
    :class:`TooManyJobs` (429) if not. The slot is the caller's once it adds the job row
    in this transaction."""
    lock(session, library)
    team = session.get(Team, library.team_id) if library.team_id else None
    allowed = teams.quota(settings, team).max_concurrent_jobs
    if teams.active_jobs(session, library) >= allowed:
        space = "the team's" if team else "your"
        msg = (f"{space} quota of {allowed} concurrent jobs (collages and print renders) is "
               "used up; try again when one has finished")
        raise TooManyJobs(msg, code="quota_exceeded", details={"limit": allowed})
    if install_active_jobs(session) >= settings.max_concurrent_jobs:
        msg = (f"{settings.max_concurrent_jobs} jobs are already queued or running; "
               "try again when one has finished")
        raise TooManyJobs(msg, details={"limit": settings.max_concurrent_jobs})
