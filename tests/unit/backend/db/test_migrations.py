from __future__ import annotations

import sqlalchemy as sa
from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext
from alembic.script import ScriptDirectory

from backend.db.migrate import alembic_config, downgrade, upgrade
from backend.db.models import Base
from backend.db.session import create_engine_for

TABLES = {"libraries", "photos", "collages", "collage_passes", "job_events", "targets",
          "users", "auth_sessions", "api_tokens", "teams", "memberships", "invites",
          "library_shares", "login_failures", "audit_log",
          "print_jobs"}


def tables(url: str) -> set[str]:
    engine = create_engine_for(url)
    try:
        return set(sa.inspect(engine).get_table_names())
    finally:
        engine.dispose()


def test_upgrade_from_empty_creates_every_table_and_downgrade_removes_them(
    sqlite_url: str,
) -> None:
    upgrade(sqlite_url)
    assert tables(sqlite_url) == TABLES | {"alembic_version"}
    upgrade(sqlite_url)  # idempotent at head
    downgrade(sqlite_url)
    assert tables(sqlite_url) == {"alembic_version"}
    upgrade(sqlite_url)
    assert tables(sqlite_url) == TABLES | {"alembic_version"}


def test_the_database_is_at_the_single_head(engine: sa.Engine) -> None:
    heads = ScriptDirectory.from_config(alembic_config()).get_heads()
    assert len(heads) == 1
    with engine.connect() as connection:
        assert MigrationContext.configure(connection).get_current_heads() == tuple(heads)


def test_migrations_match_the_models(engine: sa.Engine) -> None:
    with engine.connect() as connection:
        context = MigrationContext.configure(
            connection,
            opts={"compare_type": True, "compare_server_default": True,
                  "target_metadata": Base.metadata},
        )
        assert compare_metadata(context, Base.metadata) == []


def test_migrated_sqlite_keeps_foreign_keys_on_and_uses_wal(engine: sa.Engine) -> None:
    with engine.connect() as connection:
        assert connection.exec_driver_sql("PRAGMA foreign_keys").scalar_one() == 1
        assert connection.exec_driver_sql("PRAGMA journal_mode").scalar_one() == "wal"


def _revision_before(module_name: str) -> str:
    """The revision a migration (found by its file name, whatever its number) revises."""
    scripts = ScriptDirectory.from_config(alembic_config())
    found = next(r for r in scripts.walk_revisions() if module_name in r.path)
    return found.down_revision


def check_consent_backfill(url: str) -> None:
    """The consent revision on data made before it: old shares stay accepted; each collage
    gets the team its creator used the library through (own team, else a shared one, else
    none)."""
    upgrade(url, _revision_before("consented_shares_and_invites"))
    engine = create_engine_for(url)
    now = "2026-12-01 10:00:00"
    rows = {
        "users": [("u-member", "m@x.org"), ("u-shared", "s@x.org"), ("u-owner", "o@x.org")],
        "teams": [("t-lib",), ("t-other",)],
    }
    with engine.begin() as db:
        for ident, email in rows["users"]:
            db.execute(sa.text("insert into users (id, email, name, password_hash, is_admin, "
                               "created_at) values (:i, :e, 'n', 'h', false, :t)"),
                       {"i": ident, "e": email, "t": now})
        for (ident,) in rows["teams"]:
            db.execute(sa.text("insert into teams (id, name, created_at) values (:i, 'T', :t)"),
                       {"i": ident, "t": now})
        for team, user in (("t-lib", "u-member"), ("t-other", "u-shared")):
            db.execute(sa.text("insert into memberships (team_id, user_id, role, created_at) "
                               "values (:t, :u, 'viewer', :n)"), {"t": team, "u": user, "n": now})
        for ident, team, owner in (("l-team", "t-lib", None), ("l-own", None, "u-owner")):
            db.execute(sa.text("insert into libraries (id, name, owner_id, team_id, photo_count,"
                               " created_at, updated_at) values (:i, 'L', :o, :t, 0, :n, :n)"),
                       {"i": ident, "o": owner, "t": team, "n": now})
        db.execute(sa.text("insert into library_shares (library_id, team_id, created_at) "
                           "values ('l-team', 't-other', :n)"), {"n": now})
        for ident, library, user in (("c-own-team", "l-team", "u-member"),
                                     ("c-shared", "l-team", "u-shared"),
                                     ("c-personal", "l-own", "u-owner")):
            db.execute(sa.text("insert into collages (id, library_id, state, params, "
                               "target_key, created_by, preset, progress, levels, "
                               "cancel_requested, attempts, created_at) values (:i, :l, "
                               "'succeeded', '{}', 'k', :u, 'balanced', 1, 1, false, 0, :n)"),
                       {"i": ident, "l": library, "u": user, "n": now})
    upgrade(url)
    with engine.connect() as db:
        teams = dict(db.execute(sa.text("select id, team_id from collages")).all())
        accepted = db.execute(sa.text("select accepted_at from library_shares")).scalar_one()
    engine.dispose()
    assert teams == {"c-own-team": "t-lib", "c-shared": "t-other", "c-personal": None}
    assert accepted is not None


def test_the_consent_revision_backfills_collage_teams_and_keeps_old_shares(sqlite_url: str) -> None:
    check_consent_backfill(sqlite_url)
