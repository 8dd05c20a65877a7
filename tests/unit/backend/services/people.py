"""People with team roles, for the service tests."""

from __future__ import annotations

from sqlalchemy.orm import Session

from backend.db.models import Membership, Role, Team, User
from backend.services.access import Principal


def person(session: Session, name: str, **roles: Role) -> Principal:
    """A user with ``roles`` by team id (the teams are made if missing)."""
    session.add(User(id=name, email=f"{name}@x.org", name=name, password_hash="x"))
    for team_id, role in roles.items():
        if session.get(Team, team_id) is None:
            session.add(Team(id=team_id, name=team_id.upper()))
        session.flush()
        session.add(Membership(team_id=team_id, user_id=name, role=role))
    session.flush()
    return Principal(user_id=name, roles=roles)


