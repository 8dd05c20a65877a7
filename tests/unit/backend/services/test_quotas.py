"""Quota spaces (services.quotas, and the usage teams.usage counts in them): the lock is
held until commit and changes no row; usage is counted per space."""

from __future__ import annotations

import pytest
from sqlalchemy.orm import Session

from backend.db.models import Library, Team, User
from backend.services import quotas, teams
from backend.settings import Settings
from tests.unit.backend.services import rows
from tests.unit.backend.services.people import person


@pytest.mark.parametrize("space", ["team", "owner", "nobody"])
def test_the_space_lock_is_held_until_commit_and_changes_nothing(
        session: Session, writer_waits, space: str) -> None:
    person(session, "p")
    rows.teams(session, "a")
    lib = rows.library(session, team="a" if space == "team" else None,
                       owner="p" if space == "owner" else None)
    session.commit()
    before = (session.get(Team, "a").name, session.get(User, "p").name, lib.updated_at)
    quotas.lock_space(session, lib)
    assert writer_waits()
    session.commit()
    assert not writer_waits()
    session.expire_all()
    # a library of nobody is held through its own row: its updated_at stays as it was
    assert (session.get(Team, "a").name, session.get(User, "p").name,
            session.get(Library, lib.id).updated_at) == before


def test_usage_counts_the_photos_of_every_library_of_the_space_and_no_other(
        session: Session) -> None:
    person(session, "p")
    rows.teams(session, "a", "b")
    first, second = rows.library(session, team="a"), rows.library(session, team="a")
    mine = rows.library(session, owner="p")
    for n, (lib, size) in enumerate([(first, 10), (second, 20), (second, 30), (mine, 400),
                                     (rows.library(session, team="b"), 5000)]):
        rows.photo(session, lib, n, size=size)
    assert teams.usage(session, first) == (60, 3)
    assert teams.usage(session, mine) == (400, 1)
    assert teams.team_usage(session, "a") == {"storage_bytes": 60, "photos": 3,
                                              "active_jobs": 0}
    assert teams.usage(session, rows.library(session, owner="p")) == (400, 1)


def test_a_teams_own_quota_wins_over_the_installs_and_zero_is_a_quota(tmp_path) -> None:
    settings = Settings(data_dir=tmp_path, sample_library=False, quota_storage_bytes=100,
                        quota_photos=7, quota_jobs=3)
    assert teams.quota(settings, None) == teams.Quota(100, 7, 3)
    assert teams.quota(settings, Team(name="a")) == teams.Quota(100, 7, 3)
    own = Team(name="a", max_storage_bytes=0, max_photos=None, max_concurrent_jobs=9)
    assert teams.quota(settings, own) == teams.Quota(0, 7, 9)
