"""Quota spaces and their lock: a check of usage and the rows that use it up, as one step.

A library's quota space is its team, or its owner's personal space. Usage is not
carried in counters (nothing to drift): it is counted from the photos, after
:func:`lock_space` has taken the space's lock for the rest of the transaction, so
two requests cannot both count the same free room.

The lock is a write that changes nothing to the space's row (the team's, else the
owner's, else the library's own): on PostgreSQL it holds that row (``FOR NO KEY
UPDATE``: rows that only refer to it, such as new memberships, are not held up) until
commit; SQLite has one writer at a time, and the write takes that place until commit
(what ``BEGIN IMMEDIATE`` would do). Take it after the slow work (storing, decoding)
and just before the rows are added: it is held until the caller commits.
"""

from __future__ import annotations

import sqlalchemy as sa
from sqlalchemy.orm import Session

from backend.db.models import Library, Team, User


def lock_space(session: Session, library: Library) -> None:
    """Hold the lock of ``library``'s quota space until the transaction ends."""
    if library.team_id is not None:
        statement = sa.update(Team).where(Team.id == library.team_id).values(id=Team.id)
    elif library.owner_id is not None:
        statement = sa.update(User).where(User.id == library.owner_id).values(id=User.id)
    else:  # a library of nobody yet (the sample library before the first sign-up)
        statement = (sa.update(Library).where(Library.id == library.id)
                     .values(id=Library.id, updated_at=Library.updated_at))
    session.execute(statement, execution_options={"synchronize_session": False})
