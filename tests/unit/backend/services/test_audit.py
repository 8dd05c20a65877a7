"""The audit log (services.audit): a team's entries, newest first."""

from __future__ import annotations

from sqlalchemy.orm import Session

from backend.services import audit
from tests.unit.backend.services import rows


def test_a_teams_entries_are_its_own_newest_first_up_to_the_limit(session: Session) -> None:
    rows.teams(session, "a", "b")
    for n in range(4):
        audit.record(session, "a", None, f"step.{n}", "team", "a", {"n": n})
    audit.record(session, "b", None, "other", "team", "b")
    audit.record(session, None, None, "target.deleted", "target", "t")
    session.flush()
    assert [e.action for e in audit.entries(session, "a")] == [f"step.{n}" for n in (3, 2, 1, 0)]
    assert [e.details for e in audit.entries(session, "a", limit=2)] == [{"n": 3}, {"n": 2}]
    assert [(e.action, e.details) for e in audit.entries(session, "b")] == [("other", {})]
