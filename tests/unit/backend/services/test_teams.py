"""Teams (services.teams): who may see and change a team, members and roles, the last
owner, ownership transfer, quotas set by administrators, deletion."""

from __future__ import annotations

import pytest
import sqlalchemy as sa
from sqlalchemy.orm import Session

from backend.db.models import AuditEntry, Library, Membership, Role, Team
from backend.services import teams
from backend.services.access import Principal
from backend.services.errors import Conflict, Forbidden, InvalidInput, NotFound
from tests.unit.backend.services import rows
from tests.unit.backend.services.people import person

ADMIN = Principal(user_id="admin", is_admin=True)


@pytest.fixture
def crew(session: Session) -> dict[str, Principal]:
    """Team ``a``: an owner, an editor, a viewer; ``x`` belongs to another team."""
    return {"owner": person(session, "owner", a=Role.OWNER),
            "editor": person(session, "editor", a=Role.EDITOR),
            "viewer": person(session, "viewer", a=Role.VIEWER),
            "x": person(session, "x", b=Role.OWNER)}


def roles(session: Session, team_id: str = "a") -> dict[str, Role]:
    session.flush()
    return {user.id: role for user, role in teams.members(session, team_id)}


def last_audit(session: Session) -> tuple:
    session.flush()
    entry = session.scalars(sa.select(AuditEntry).order_by(AuditEntry.id.desc())).first()
    return entry.action, entry.subject_id, entry.details


@pytest.mark.parametrize(("who", "need", "outcome"), [
    ("x", None, NotFound), ("viewer", None, Role.VIEWER), ("viewer", Role.EDITOR, Forbidden),
    ("editor", Role.EDITOR, Role.EDITOR), ("editor", Role.OWNER, Forbidden),
    ("owner", Role.OWNER, Role.OWNER), ("admin", Role.OWNER, None)])
def test_a_team_is_seen_by_its_members_and_changed_by_the_role_needed(
        session: Session, crew, who, need, outcome) -> None:
    principal = ADMIN if who == "admin" else crew[who]
    if isinstance(outcome, type):
        with pytest.raises(outcome) as refused:
            teams.team(session, principal, "a", need=need)
        assert refused.value.code == ("team_not_found" if outcome is NotFound else "forbidden")
    else:
        row, role = teams.team(session, principal, "a", need=need)
        assert (row.id, role) == ("a", outcome)


def test_the_creator_owns_a_new_team_and_only_owners_rename_it(session: Session,
                                                              crew) -> None:
    made = teams.create(session, crew["viewer"], "  Night   shift ")
    assert made.name == "Night shift" and roles(session, made.id) == {"viewer": Role.OWNER}
    with pytest.raises(InvalidInput):
        teams.create(session, crew["viewer"], " ")
    with pytest.raises(Forbidden):
        teams.rename(session, crew["editor"], "a", "Mine")
    teams.rename(session, crew["owner"], "a", "Renamed")
    assert last_audit(session) == ("team.renamed", "a", {"from": "A", "to": "Renamed"})


def test_roles_change_but_a_team_keeps_an_owner(session: Session, crew) -> None:
    owner = crew["owner"]
    with pytest.raises(Conflict) as last:
        teams.set_role(session, owner, "a", "owner", Role.EDITOR)
    assert last.value.code == "last_owner"
    with pytest.raises(Forbidden):
        teams.set_role(session, crew["editor"], "a", "viewer", Role.EDITOR)
    with pytest.raises(NotFound):
        teams.set_role(session, owner, "a", "x", Role.EDITOR)
    teams.set_role(session, owner, "a", "editor", Role.OWNER)
    assert last_audit(session) == ("member.role", "editor", {"from": "editor", "to": "owner"})
    teams.set_role(session, owner, "a", "owner", Role.VIEWER)  # two owners: one may step down
    assert roles(session) == {"editor": Role.OWNER, "owner": Role.VIEWER,
                              "viewer": Role.VIEWER}


def test_members_leave_owners_remove_and_the_last_owner_stays(session: Session,
                                                             crew) -> None:
    with pytest.raises(Forbidden):  # an editor may not remove someone else
        teams.remove_member(session, crew["editor"], "a", "viewer")
    teams.remove_member(session, crew["viewer"], "a", "viewer")  # but anyone may leave
    assert last_audit(session) == ("member.left", "viewer", {})
    teams.remove_member(session, crew["owner"], "a", "editor")
    assert last_audit(session) == ("member.removed", "editor", {})
    with pytest.raises(Conflict):
        teams.remove_member(session, crew["owner"], "a", "owner")
    assert roles(session) == {"owner": Role.OWNER}


def test_a_transfer_makes_the_member_owner_and_the_old_owner_an_editor(session: Session,
                                                                       crew) -> None:
    with pytest.raises(NotFound):
        teams.transfer(session, crew["owner"], "a", "x")
    teams.transfer(session, crew["owner"], "a", "viewer")
    assert roles(session) == {"owner": Role.EDITOR, "editor": Role.EDITOR,
                              "viewer": Role.OWNER}


def test_quotas_are_set_by_an_administrator_and_none_restores_the_default(
        session: Session, crew) -> None:
    with pytest.raises(Forbidden):
        teams.set_quotas(session, crew["owner"], "a", max_photos=10)
    with pytest.raises(InvalidInput) as negative:
        teams.set_quotas(session, ADMIN, "a", max_photos=-1)
    assert negative.value.details == {"field": "max_photos"}
    teams.set_quotas(session, ADMIN, "a", max_photos=10, max_concurrent_jobs=0)
    team = session.get(Team, "a")
    assert (team.max_photos, team.max_concurrent_jobs) == (10, 0)
    teams.set_quotas(session, ADMIN, "a", max_photos=None)
    assert (team.max_photos, team.max_concurrent_jobs) == (None, 0)


def test_deleting_a_team_is_for_owners_and_takes_its_libraries_and_memberships(
        session: Session, crew) -> None:
    lib_id = rows.library(session, team="a").id
    mine_id = rows.library(session, owner="owner").id
    with pytest.raises(Forbidden):
        teams.delete(session, crew["editor"], "a")
    teams.delete(session, crew["owner"], "a")
    session.flush()
    session.expire_all()
    assert session.get(Team, "a") is None and session.get(Library, lib_id) is None
    assert session.get(Library, mine_id) is not None
    assert session.scalar(sa.select(sa.func.count()).select_from(Membership)
                          .where(Membership.team_id == "a")) == 0
